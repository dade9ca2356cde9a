# SPDX-License-Identifier: MPL-2.0
"""Tests of the Cura post-processing script plugins/cura/ShrinkMorph.py, outside Cura.

The script runs against fake `shrink-morph` programs written by the tests (argument passing,
chunk layout, every failure mode) and, when SHRINK_MORPH_EXE names a real binary (tests/cura.rs
sets it), against the real program on CuraEngine output. Standard library only:
`python3 -m unittest discover -s tests/cura -v`.
"""

import json
import os
import re
import stat
import sys
import tempfile
import textwrap
import time
import unittest
from unittest import mock

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
FIXTURES = os.path.join(os.path.dirname(REPO), "shared", "fixtures")

# The stand-in `Script` module lives next to this file (on sys.path under unittest discover);
# the script under test is imported as a top-level module, so its `from ..Script` falls back.
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(REPO, "plugins", "cura"))
import ShrinkMorph  # noqa: E402


def read_fixture(name):
    path = os.path.join(FIXTURES, name)
    if not os.path.isfile(path):
        raise AssertionError("missing slicer fixture {} (shared/ beside the repository)".format(path))
    with open(path, encoding="utf-8", newline="") as fixture:
        return fixture.read()


def split_as_cura_does(gcode):
    """The list Cura's PostProcessingPlugin hands to `execute` for this CuraEngine output.

    This mimics Cura, which receives the engine's output in pieces: the header (sent apart,
    as the G-code prefix; the command-line engine writes it at the top, before its
    `;Generated with Cura_SteamEngine` line), then the start G-code up to `;LAYER_COUNT:`,
    then one piece per layer from its `;LAYER:` line to its closing `;TIME_ELAPSED:` line,
    then the end G-code.
    """
    lines = gcode.splitlines(keepends=True)
    generated = next(i for i, line in enumerate(lines) if line.startswith(";Generated with Cura"))
    layer_starts = [i for i, line in enumerate(lines) if line.startswith(";LAYER:")]
    last_elapsed = max(i for i, line in enumerate(lines) if line.startswith(";TIME_ELAPSED:"))
    bounds = [generated] + layer_starts + [last_elapsed + 1]
    chunks = ["".join(lines[:generated])]
    chunks += ["".join(lines[start:stop]) for start, stop in zip(bounds, bounds[1:])]
    chunks.append("".join(lines[last_elapsed + 1 :]))
    return chunks


# A fake `shrink-morph`: records its arguments and the file it got in call.json next to
# itself, then acts like `post-process` in the way MODE says.
FAKE_PROGRAM = textwrap.dedent(
    '''\
    #!{python}
    import json, os, sys, time
    MODE = {mode!r}
    gcode_path = sys.argv[-1]
    with open(gcode_path, encoding="utf-8", newline="") as gcode_file:
        text = gcode_file.read()
    with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "call.json"), "w") as call:
        json.dump({{"argv": sys.argv[1:], "input": text}}, call)
    if MODE == "fail":
        sys.stderr.write("flattening the target\\nerror: /x/target.obj: the mesh is not a disc\\n")
        sys.exit(2)
    if MODE == "panic":
        sys.stderr.write("thread 'main' panicked at src/main.rs:1:1:\\nindex out of bounds\\n")
        sys.exit(101)
    if MODE == "sleep":
        time.sleep(60)
    lines = text.splitlines(keepends=True)
    first_layer = next(i for i, line in enumerate(lines) if line.startswith(";LAYER:"))
    last_elapsed = max(i for i, line in enumerate(lines) if line.startswith(";TIME_ELAPSED:"))
    start = "".join(
        ";LAYER_COUNT:3\\n" if line.startswith(";LAYER_COUNT:") else line
        for line in lines[:first_layer]
    )
    layers = "".join(
        ";LAYER:{{0}}\\n;fake morphing layer {{0}}\\nG1 X1 Y1 E1\\n".format(n) for n in range(3)
    )
    end = "".join(lines[last_elapsed + 1 :])
    if MODE == "no-layers":
        layers = ""
    with open(gcode_path + ".new", "w", encoding="utf-8", newline="") as out:
        out.write(start + layers + end)
    os.replace(gcode_path + ".new", gcode_path)
    '''
)


def write_fake_program(directory, mode, name="shrink-morph"):
    path = os.path.join(directory, name)
    with open(path, "w") as program:
        program.write(FAKE_PROGRAM.format(python=sys.executable, mode=mode))
    os.chmod(path, os.stat(path).st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return path


class Recorder:
    """Stands in for UM.Logger and UM.Message, recording what the script reports."""

    def __init__(self):
        self.logged = []
        self.shown = []

    def log(self, level, message, *args):
        self.logged.append((level, message % args if args else message))

    def message(self, text, **options):
        recorder = self

        class Shown:
            def show(self):
                recorder.shown.append((text, options))

        return Shown()


@unittest.skipIf(os.name == "nt", "the fake programs are POSIX scripts")
class ShrinkMorphScriptTest(unittest.TestCase):
    def setUp(self):
        self.work = tempfile.TemporaryDirectory()
        self.addCleanup(self.work.cleanup)
        self.data = split_as_cura_does(read_fixture("cura_plate_marlin.gcode"))
        self.target = os.path.join(self.work.name, "target shape.obj")
        with open(self.target, "w") as target:
            target.write("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
        self.recorder = Recorder()
        for name, value in (("Logger", self.recorder), ("Message", self.recorder.message)):
            patcher = mock.patch.object(ShrinkMorph, name, value)
            patcher.start()
            self.addCleanup(patcher.stop)

    def script(self, mode, **settings):
        script = ShrinkMorph.ShrinkMorph()
        script.set_setting("executable", write_fake_program(self.work.name, mode))
        script.set_setting("target", self.target)
        for key, value in settings.items():
            script.set_setting(key, value)
        return script

    def call(self):
        with open(os.path.join(self.work.name, "call.json")) as call:
            return json.load(call)

    def assert_failed_unchanged(self, data, result, *reason_parts):
        """The failure contract: every chunk unchanged but an error comment ending the header,
        an error in the log, and a message that says the plate will not morph."""
        self.assertEqual(result[1:], data[1:])
        self.assertTrue(result[0].startswith(data[0]))
        comment = result[0][len(data[0]) :]
        self.assertTrue(comment.startswith(ShrinkMorph.ERROR_COMMENT), comment)
        self.assertTrue(comment.endswith("\n") and comment.count("\n") == 1, comment)
        for part in reason_parts:
            self.assertIn(part, comment)
        self.assertTrue(any(level == "e" for level, _ in self.recorder.logged))
        self.assertEqual(len(self.recorder.shown), 1)
        text, options = self.recorder.shown[0]
        self.assertIn("will NOT morph", text)
        self.assertEqual(options.get("lifetime"), 0)  # stays until the user closes it
        for part in reason_parts:
            self.assertIn(part, text)

    def test_fixture_split_matches_the_engine_layout(self):
        data = self.data
        self.assertEqual(len(data), 1 + 1 + 10 + 1)
        self.assertTrue(data[0].startswith(";FLAVOR:Marlin\n"))
        self.assertTrue(data[1].startswith(";Generated with Cura_SteamEngine"))
        self.assertTrue(data[1].endswith(";LAYER_COUNT:10\n"))
        for n, chunk in enumerate(data[2:-1]):
            self.assertTrue(chunk.startswith(";LAYER:{}\n".format(n)))
        self.assertTrue(data[-1].endswith(";End of Gcode\n"))
        self.assertEqual("".join(data), read_fixture("cura_plate_marlin.gcode"))

    def test_splitting_unchanged_engine_output_gives_back_cura_chunks(self):
        for name in ("cura_plate_marlin.gcode", "cura_plate_marlin_relE.gcode"):
            data = split_as_cura_does(read_fixture(name))
            self.assertEqual(ShrinkMorph.split_like_cura("".join(data), data[0], data[-1]), data)

    def test_settings_string_declares_every_setting_execute_reads(self):
        script = self.script("rewrite")
        description = json.loads(script.getSettingDataString())
        self.assertEqual(description["version"], 2)
        self.assertEqual(description["key"], "ShrinkMorph")  # the file and class name
        defaults = {key: s["default_value"] for key, s in description["settings"].items()}
        self.assertEqual(defaults["executable"], "shrink-morph")
        self.assertEqual(defaults["target"], "")
        self.assertEqual(defaults["width_mm"], 100)
        self.assertEqual(defaults["smoothing"], 0)
        self.assertEqual(defaults["extra_args"], "")
        self.assertEqual(defaults["timeout_min"], 30)
        script.set_setting("extra_args", "--quiet")
        self.assertNotIn(ShrinkMorph.ERROR_COMMENT, script.execute(list(self.data))[0])
        # The stand-in raises on undeclared keys; this checks the run read them all.
        self.assertEqual(script.setting_keys_read, set(defaults))

    def test_round_trip_keeps_header_start_and_end_and_marks_layers(self):
        data = list(self.data)
        script = self.script("rewrite")
        result = script.execute(data)
        self.assertEqual(data, self.data, "execute must not modify Cura's list")
        self.assertEqual(result[0], self.data[0])
        self.assertEqual(result[1], self.data[1].replace(";LAYER_COUNT:10", ";LAYER_COUNT:3"))
        self.assertEqual(result[-1], self.data[-1])
        self.assertEqual(len(result), 2 + 3 + 1)
        for n, chunk in enumerate(result[2:-1]):
            self.assertEqual(chunk, ";LAYER:{0}\n;fake morphing layer {0}\nG1 X1 Y1 E1\n".format(n))
        self.assertEqual(self.call()["input"], "".join(self.data))
        self.assertFalse(self.recorder.shown)

    def test_arguments_reach_the_program_with_the_file_last(self):
        script = self.script(
            "rewrite", width_mm=80.5, smoothing=0.1, extra_args="--material generic-pla --layers 10"
        )
        script.execute(list(self.data))
        argv = self.call()["argv"]
        self.assertEqual(
            argv[:-1],
            ["post-process", "--target", self.target, "--width", "80.5", "--smoothing", "0.1"]
            + ["--material", "generic-pla", "--layers", "10"],
        )
        self.assertTrue(argv[-1].endswith(".gcode"))
        self.assertFalse(os.path.exists(os.path.dirname(argv[-1])), "temporary folder left")

    def test_extra_arguments_are_split_like_a_shell(self):
        script = self.script("rewrite", extra_args="--material '/my profiles/pla.toml'")
        script.execute(list(self.data))
        self.assertEqual(self.call()["argv"][-3:-1], ["--material", "/my profiles/pla.toml"])
        script.set_setting("extra_args", "--material 'unclosed")
        self.assert_failed_unchanged(self.data, script.execute(list(self.data)), "extra arguments")

    def test_program_is_found_on_path_by_default(self):
        script = self.script("rewrite")
        script.set_setting("executable", "shrink-morph")
        path = self.work.name + os.pathsep + os.environ.get("PATH", "")
        with mock.patch.dict(os.environ, {"PATH": path}):
            result = script.execute(list(self.data))
        self.assertEqual(result[2], ";LAYER:0\n;fake morphing layer 0\nG1 X1 Y1 E1\n")

    def test_missing_program_is_reported(self):
        for executable in ("/nonexistent/shrink-morph", "shrink-morph-not-installed-anywhere"):
            self.recorder.shown.clear()
            script = self.script("rewrite", executable=executable)
            result = script.execute(list(self.data))
            self.assert_failed_unchanged(
                self.data, result, "cannot find the shrink-morph program", executable
            )

    def test_program_error_line_is_reported_and_data_unchanged(self):
        result = self.script("fail").execute(list(self.data))
        self.assert_failed_unchanged(
            self.data, result, "exited with code 2", "error: /x/target.obj: the mesh is not a disc"
        )
        self.assertNotIn("flattening the target", result[0])

    def test_crash_without_error_line_reports_its_last_line(self):
        result = self.script("panic").execute(list(self.data))
        self.assert_failed_unchanged(self.data, result, "exited with code 101", "index out of bounds")

    def test_output_without_layers_is_a_failure(self):
        result = self.script("no-layers").execute(list(self.data))
        self.assert_failed_unchanged(self.data, result, "no ';LAYER:' line")

    def test_time_limit_stops_the_program(self):
        script = self.script("sleep", timeout_min=0.02)
        started = time.monotonic()
        result = script.execute(list(self.data))
        self.assertLess(time.monotonic() - started, 20.0)
        self.assert_failed_unchanged(self.data, result, "did not finish within 0.02 minutes")
        self.assertFalse(os.path.exists(os.path.dirname(self.call()["argv"][-1])))

    def test_missing_or_bad_target_is_reported_before_running(self):
        cases = (
            ("", "no target shape"),
            (os.path.join(self.work.name, "absent.obj"), "does not exist"),
            ("relative/shape.obj", "not an absolute path"),
        )
        for target, reason in cases:
            self.recorder.shown.clear()
            result = self.script("rewrite", target=target).execute(list(self.data))
            self.assert_failed_unchanged(self.data, result, reason)
            self.assertFalse(os.path.exists(os.path.join(self.work.name, "call.json")))

    def test_target_line_in_start_gcode_replaces_the_setting(self):
        data = list(self.data)
        data[1] = data[1].replace("G28 ;Home\n", "G28 ;Home\n; shrink-morph target = /a/cap.obj\n")
        result = self.script("rewrite", target="").execute(data)
        self.assertEqual(result[1], data[1].replace(";LAYER_COUNT:10", ";LAYER_COUNT:3"))
        self.assertNotIn("--target", self.call()["argv"])

    def test_bad_number_setting_is_reported(self):
        result = self.script("rewrite", width_mm="wide").execute(list(self.data))
        self.assert_failed_unchanged(self.data, result, "plate width 'wide' is not a number")

    def test_unexpected_error_is_reported_too(self):
        failing = mock.patch.object(
            ShrinkMorph.tempfile, "mkdtemp", side_effect=OSError(28, "No space left on device")
        )
        with failing:
            result = self.script("rewrite").execute(list(self.data))
        self.assert_failed_unchanged(self.data, result, "OSError", "No space left on device")

    def test_data_not_in_cura_layout_is_reported(self):
        flat = ["".join(self.data)]
        result = self.script("rewrite").execute(flat)
        self.assertEqual(result[1:], [])
        self.assertIn("not in Cura's layout", result[0])


class SplitLikeCuraTest(unittest.TestCase):
    """The fallbacks of the chunk-splitting rule, when the program changed header or end."""

    HEADER = ";FLAVOR:Marlin\n;TIME:6666\n"
    START = ";Generated with Cura_SteamEngine 4.13.0\nG28\n;LAYER_COUNT:2\n"
    END = "G1 F3600 E1690.9\nM140 S0\n;End of Gcode\n"

    def split(self, text):
        chunks = ShrinkMorph.split_like_cura(text, self.HEADER, self.END)
        self.assertEqual("".join(chunks), text)
        return chunks

    def test_changed_header_keeps_its_line_count(self):
        header = self.HEADER.replace("6666", "3707")
        chunks = self.split(header + self.START + ";LAYER:0\nG1 E1\n;LAYER:1\nG1 E2\n" + self.END)
        self.assertEqual(chunks, [header, self.START, ";LAYER:0\nG1 E1\n", ";LAYER:1\nG1 E2\n", self.END])

    def test_changed_first_end_line_stays_with_the_last_layer(self):
        end = self.END.replace("E1690.9", "E2.5")
        chunks = self.split(self.HEADER + self.START + ";LAYER:0\nG1 E1\n" + end)
        self.assertEqual(chunks[2], ";LAYER:0\nG1 E1\nG1 F3600 E2.5\n")
        self.assertEqual(chunks[3], "M140 S0\n;End of Gcode\n")

    def test_end_after_time_elapsed_when_it_differs(self):
        end = "M104 S0\n;End\n"
        chunks = self.split(self.HEADER + self.START + ";LAYER:0\nG1 E1\n;TIME_ELAPSED:9\n" + end)
        self.assertEqual(chunks[-2:], [";LAYER:0\nG1 E1\n;TIME_ELAPSED:9\n", end])

    def test_unchanged_end_wins_over_time_elapsed(self):
        layer = ";LAYER:0\nG1 E1\n;TIME_ELAPSED:9\nG92 E1690.9\n"
        chunks = self.split(self.HEADER + self.START + layer + self.END)
        self.assertEqual(chunks[-2:], [layer, self.END])

    def test_end_matching_never_takes_the_last_layer_marker(self):
        end = ";LAYER:0\nM84\n"  # a user's end G-code may hold any comment
        chunks = ShrinkMorph.split_like_cura(self.HEADER + self.START + end, self.HEADER, end)
        self.assertEqual(chunks[-2:], [";LAYER:0\n", "M84\n"])

    def test_unrelated_end_gives_an_empty_end_chunk(self):
        chunks = self.split(self.HEADER + self.START + ";LAYER:0\nG1 E1\nM84\n")
        self.assertEqual(chunks[-2:], [";LAYER:0\nG1 E1\nM84\n", ""])

    def test_end_never_reaches_into_the_last_layer_marker(self):
        chunks = self.split(self.HEADER + self.START + ";LAYER:0\n;End of Gcode\n")
        self.assertEqual(chunks[-2:], [";LAYER:0\n", ";End of Gcode\n"])
        chunks = self.split(self.HEADER + self.START + ";LAYER:0\n")
        self.assertEqual(chunks[-2:], [";LAYER:0\n", ""])

    def test_header_never_reaches_into_a_layer(self):
        chunks = self.split(";FLAVOR:Marlin\n;LAYER:0\nG1 E1\n")
        self.assertEqual(chunks[:3], [";FLAVOR:Marlin\n", "", ";LAYER:0\nG1 E1\n"])

    def test_no_layer_is_a_failure(self):
        with self.assertRaises(ShrinkMorph.ShrinkMorphFailure):
            ShrinkMorph.split_like_cura(self.HEADER + self.START + self.END, self.HEADER, self.END)


def extrusion_per_chunk(chunks):
    """Filament pushed (mm, retractions negative) by each chunk's moves, tracking the E mode
    (M82/M83, G90/G91 as Marlin applies them to E) and G92 resets across chunks."""
    e_mm, absolute_e, totals = 0.0, True, []
    for chunk in chunks:
        pushed_mm, largest_move_mm = 0.0, 0.0
        for line in chunk.splitlines():
            code = line.split(";", 1)[0].split()
            if not code:
                continue
            word = code[0].upper()
            e_words = [float(w[1:]) for w in code[1:] if w[:1] in ("E", "e") and len(w) > 1]
            if word in ("M82", "G90"):
                absolute_e = True
            elif word in ("M83", "G91"):
                absolute_e = False
            elif word == "G92" and e_words:
                e_mm = e_words[0]
            elif word in ("G0", "G1") and e_words:
                delta_mm = e_words[0] - e_mm if absolute_e else e_words[0]
                e_mm = e_words[0] if absolute_e else e_mm + delta_mm
                pushed_mm += delta_mm
                largest_move_mm = max(largest_move_mm, delta_mm)
        totals.append((pushed_mm, largest_move_mm))
    return totals


@unittest.skipUnless(
    os.path.isfile(os.environ.get("SHRINK_MORPH_EXE", "")),
    "SHRINK_MORPH_EXE does not name the shrink-morph binary",
)
class RealProgramTest(unittest.TestCase):
    """The real `shrink-morph post-process` on CuraEngine output, through the script."""

    def test_real_program_on_cura_output(self):
        for name in ("cura_plate_marlin.gcode", "cura_plate_marlin_relE.gcode"):
            with self.subTest(fixture=name):
                data = split_as_cura_does(read_fixture(name))
                script = ShrinkMorph.ShrinkMorph()
                script.set_setting("executable", os.environ["SHRINK_MORPH_EXE"])
                script.set_setting("target", os.path.join(REPO, "examples", "meshes", "cap.obj"))
                script.set_setting("width_mm", 60.0)
                with mock.patch.object(ShrinkMorph, "Message", None):
                    result = script.execute(list(data))
                self.assertNotIn(ShrinkMorph.ERROR_COMMENT, result[0])
                # The header keeps its keys; time, filament and extent are the new print's.
                keys = lambda chunk: [line.split(":", 1)[0] for line in chunk.splitlines()]
                self.assertEqual(keys(result[0]), keys(data[0]))
                self.assertNotIn(";TIME:6666", result[0])
                layers = result[2:-1]
                self.assertGreater(len(layers), 0)
                for n, chunk in enumerate(layers):
                    self.assertTrue(chunk.startswith(";LAYER:{}\n".format(n)), chunk[:40])
                count = re.search(r"^;LAYER_COUNT:(\d+)$", result[1], re.MULTILINE)
                self.assertIsNotNone(count)
                self.assertEqual(int(count.group(1)), len(layers))
                # Cura's start G-code is kept; our set-up lines follow it, before `;LAYER:0`.
                self.assertTrue(
                    re.sub(r";LAYER_COUNT:\d+", "", result[1]).startswith(
                        re.sub(r";LAYER_COUNT:\d+", "", data[1])
                    )
                )
                self.assertTrue(result[-1].endswith(";End of Gcode\n"), result[-1][-80:])
                pushed = extrusion_per_chunk(result)
                self.assertGreater(sum(p for p, _ in pushed[2:-1]), 100.0)
                # The end G-code (its absolute-E retraction included) must not extrude: that
                # would mean the program left the slicer's E values out of step with its own.
                self.assertLessEqual(pushed[-1][1], 0.0, result[-1][:200])


if __name__ == "__main__":
    unittest.main()
