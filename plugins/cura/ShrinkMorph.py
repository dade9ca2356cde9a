# SPDX-License-Identifier: MPL-2.0
"""Shrink & Morph post-processing script for Cura's PostProcessingPlugin.

Cura hands a post-processing script the sliced G-code as a list of chunks (header, start
G-code, one chunk per layer, end G-code). This script writes them to a temporary file, runs
``shrink-morph post-process`` on it (which replaces the slicer's layers by a plate that morphs
into the target shell and rewrites the file in place), and splits the rewritten file back into
Cura's chunk layout, so that scripts running after this one still find what they expect.

Install: copy this file into Cura's ``scripts`` folder (see plugins/cura/README.md).
Python 3.8+, standard library only.
"""

import json
import os
import re
import shlex
import shutil
import subprocess
import tempfile
from typing import List

try:
    # Inside Cura: the PostProcessingPlugin package provides the base class.
    from ..Script import Script
except ImportError:
    # Outside Cura (the tests in tests/cura/): a stand-in module named `Script` on sys.path.
    from Script import Script

try:
    from UM.Logger import Logger
except ImportError:  # outside Cura
    Logger = None

try:
    from UM.Message import Message
except ImportError:  # outside Cura
    Message = None


# The comment the script adds to the header when it fails (see `ShrinkMorph.execute`).
ERROR_COMMENT = ";shrink-morph error: "

# A start G-code line that names the target, read by `shrink-morph post-process` itself.
_TARGET_LINE = re.compile(r"^;\s*shrink-morph target\s*=\s*(\S.*?)\s*$", re.MULTILINE)

_SETTINGS = {
    "name": "Shrink & Morph",
    "key": "ShrinkMorph",
    "metadata": {},
    "version": 2,
    "settings": {
        "target": {
            "label": "Target shape (OBJ)",
            "description": "Absolute path of the shell (a triangle mesh in OBJ format) the "
            "plate morphs into. May stay empty if the start G-code has a line "
            "'; shrink-morph target = /path/to/shape.obj'.",
            "type": "str",
            "default_value": "",
        },
        "executable": {
            "label": "shrink-morph program",
            "description": "The shrink-morph executable: a full path, or a name found on PATH.",
            "type": "str",
            "default_value": "shrink-morph",
        },
        "width_mm": {
            "label": "Plate width",
            "description": "Largest extent of the flat plate.",
            "unit": "mm",
            "type": "float",
            "default_value": 100,
            "minimum_value": "1",
        },
        "smoothing": {
            "label": "Smoothing",
            "description": "Smoothing weight of the path directions (0.1 suits a hemisphere, "
            "a face or a hat; 0 means none).",
            "type": "float",
            "default_value": 0,
            "minimum_value": "0",
        },
        "extra_args": {
            "label": "Extra arguments",
            "description": "More shrink-morph post-process options, split like a shell command "
            "line, e.g. --material generic-pla --layers 10. Use forward slashes in paths.",
            "type": "str",
            "default_value": "",
        },
        "timeout_min": {
            "label": "Time limit",
            "description": "Stop shrink-morph and report a failure after this many minutes.",
            "unit": "min",
            "type": "float",
            "default_value": 30,
            "minimum_value": "0.1",
        },
    },
}


class ShrinkMorphFailure(Exception):
    """A failure the user must see: its text is shown, logged and written into the G-code."""


class ShrinkMorph(Script):
    """Replaces Cura's flat toolpaths by a Shrink & Morph plate computed by shrink-morph."""

    def getSettingDataString(self) -> str:
        return json.dumps(_SETTINGS)

    def execute(self, data: List[str]) -> List[str]:
        """Returns the rewritten chunks, or on failure the unchanged chunks plus an error comment.

        Why not raise on failure: Cura only logs a script's exception and then saves the
        unchanged flat plate all the same, marked ``;POSTPROCESSED``; a user would print a
        plate that does not morph without noticing. So a failure is logged, shown in a Cura
        message, and written as a ``;shrink-morph error: ...`` comment at the end of the header
        (after any ``;END_OF_HEADER`` a printer parses), leaving every G-code command unchanged.
        """
        try:
            result = self._run(data)
        except ShrinkMorphFailure as failure:
            return self._report_failure(data, str(failure))
        except Exception as error:  # e.g. no space for the temporary file: just as visible
            return self._report_failure(data, "{}: {}".format(type(error).__name__, error))
        if Logger is not None:
            Logger.log("i", "shrink-morph post-process replaced %d layers", len(result) - 3)
        return result

    def _run(self, data: List[str]) -> List[str]:
        if len(data) < 3 or not any(_layer_starts(chunk) for chunk in data):
            raise ShrinkMorphFailure(
                "the G-code is not in Cura's layout (header, start G-code, layers, end G-code)"
            )
        arguments = self._arguments(data)
        executable = self._find_executable()
        timeout_s = self._number("timeout_min", "time limit") * 60.0
        work_dir = tempfile.mkdtemp(prefix="shrink-morph-cura-")
        try:
            gcode_path = os.path.join(work_dir, "plate.gcode")
            # newline="" keeps "\n" as is on Windows, so the file holds exactly Cura's text.
            with open(gcode_path, "w", encoding="utf-8", newline="") as gcode_file:
                gcode_file.write("".join(data))
            self._run_program([executable, "post-process"] + arguments + [gcode_path], timeout_s)
            try:
                with open(gcode_path, "r", encoding="utf-8", newline="") as gcode_file:
                    rewritten = gcode_file.read()
            except (OSError, UnicodeDecodeError) as error:
                raise ShrinkMorphFailure("cannot read the rewritten G-code: {}".format(error))
        finally:
            shutil.rmtree(work_dir, ignore_errors=True)
        return split_like_cura(rewritten, data[0], data[-1])

    def _arguments(self, data: List[str]) -> List[str]:
        """The options of `shrink-morph post-process`, without the G-code file."""
        arguments = []  # type: List[str]
        target = self._text("target")
        if target:
            target = os.path.expanduser(target)
            if not os.path.isabs(target):
                # Cura's working directory is not something a user knows or controls.
                raise ShrinkMorphFailure(
                    "the target '{}' is not an absolute path".format(target)
                )
            if not os.path.isfile(target):
                raise ShrinkMorphFailure("the target '{}' does not exist".format(target))
            arguments += ["--target", target]
        elif _TARGET_LINE.search(_before_first_layer(data)) is None:
            raise ShrinkMorphFailure(
                "no target shape: set 'Target shape (OBJ)' in the script's settings, or add "
                "a line '; shrink-morph target = /path/to/shape.obj' to the start G-code"
            )
        arguments += ["--width", repr(self._number("width_mm", "plate width"))]
        arguments += ["--smoothing", repr(self._number("smoothing", "smoothing"))]
        try:
            arguments += shlex.split(self._text("extra_args"))
        except ValueError as error:
            raise ShrinkMorphFailure("cannot split the extra arguments: {}".format(error))
        return arguments

    def _find_executable(self) -> str:
        name = os.path.expanduser(self._text("executable") or "shrink-morph")
        found = shutil.which(name)
        if found is None:
            raise ShrinkMorphFailure(
                "cannot find the shrink-morph program '{}' (or it is not executable): set "
                "'shrink-morph program' to the full path of the executable".format(name)
            )
        return found

    def _run_program(self, command: List[str], timeout_s: float) -> None:
        if Logger is not None:
            Logger.log("i", "Running %s", " ".join(shlex.quote(part) for part in command))
        try:
            finished = subprocess.run(
                command,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                timeout=timeout_s,
                # No console window pops up on Windows.
                creationflags=getattr(subprocess, "CREATE_NO_WINDOW", 0),
            )
        except subprocess.TimeoutExpired:
            raise ShrinkMorphFailure(
                "shrink-morph did not finish within {:g} minutes (setting 'Time limit')".format(
                    timeout_s / 60.0
                )
            )
        except OSError as error:
            raise ShrinkMorphFailure("cannot run '{}': {}".format(command[0], error))
        stderr = finished.stderr.decode("utf-8", errors="replace")
        if finished.returncode != 0:
            raise ShrinkMorphFailure(
                "shrink-morph exited with code {}: {}".format(
                    finished.returncode, _error_line(stderr)
                )
            )
        if Logger is not None and stderr.strip():
            Logger.log("i", "shrink-morph: %s", stderr.strip())

    def _report_failure(self, data: List[str], reason: str) -> List[str]:
        reason = " ".join(reason.split())  # one comment line, whatever the program printed
        if Logger is not None:
            Logger.log("e", "Shrink & Morph failed: %s", reason)
        if Message is not None:
            text = (
                "{}\n\nThe G-code is Cura's unchanged flat plate: it will NOT morph. Fix the "
                "problem, then slice again before saving (Cura post-processes a slice only "
                "once).".format(reason)
            )
            options = {"lifetime": 0, "title": "Shrink & Morph failed"}
            if hasattr(Message, "MessageType"):  # Cura 4.10 and later
                options["message_type"] = Message.MessageType.ERROR
            Message(text, **options).show()
        header = data[0] if data[0].endswith("\n") or not data[0] else data[0] + "\n"
        return [header + ERROR_COMMENT + reason + "\n"] + list(data[1:])

    def _text(self, key: str) -> str:
        value = self.getSettingValueByKey(key)
        return "" if value is None else str(value).strip()

    def _number(self, key: str, label: str) -> float:
        value = self.getSettingValueByKey(key)
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ShrinkMorphFailure("the {} '{}' is not a number".format(label, value))
        if number != number or number in (float("inf"), float("-inf")):
            raise ShrinkMorphFailure("the {} '{}' is not a finite number".format(label, value))
        return number


def split_like_cura(text: str, header: str, end_gcode: str) -> List[str]:
    """Splits a whole G-code file into Cura's chunk layout; joining the chunks gives ``text``.

    ``header`` and ``end_gcode`` are the first and last chunks Cura gave the script. The rule:

    1. Header: ``header`` itself if the text starts with it; otherwise (the program updated
       some values) as many lines as ``header`` has, but none from the first layer on.
    2. Start G-code: from there up to the first line starting with ``;LAYER:``.
    3. One chunk per ``;LAYER:`` line, up to the next one; the last layer ends where the end
       G-code starts.
    4. End G-code, after the last ``;LAYER:`` line: ``end_gcode`` itself if the text ends with
       it; otherwise what follows the last ``;TIME_ELAPSED:`` line (CuraEngine ends each layer
       with one); otherwise the trailing lines the text has in common with ``end_gcode``
       (the program may have changed its first lines, e.g. an absolute-E retraction).
       Without any of these, the end chunk is empty.

    Raises ``ShrinkMorphFailure`` if the text has no ``;LAYER:`` line after the header.
    """
    if header and text.startswith(header):
        head, lines = header, _lines(text[len(header) :])
    else:
        all_lines = _lines(text)
        header_end = len(_lines(header))
        for index, line in enumerate(all_lines[:header_end]):
            if line.startswith(";LAYER:"):
                header_end = index
                break
        head, lines = "".join(all_lines[:header_end]), all_lines[header_end:]
    layer_starts = [index for index, line in enumerate(lines) if line.startswith(";LAYER:")]
    if not layer_starts:
        raise ShrinkMorphFailure("the rewritten G-code has no ';LAYER:' line")
    end_start = _end_gcode_start(lines, layer_starts[-1], end_gcode)
    chunks = [head, "".join(lines[: layer_starts[0]])]
    bounds = layer_starts + [end_start]
    for start, stop in zip(bounds, bounds[1:]):
        chunks.append("".join(lines[start:stop]))
    chunks.append("".join(lines[end_start:]))
    return chunks


def _lines(text: str) -> List[str]:
    """The lines of ``text``, each with its ``\n`` (only ``\n`` ends a line in G-code)."""
    lines = [line + "\n" for line in text.split("\n")]
    lines[-1] = lines[-1][:-1]
    return lines if lines[-1] else lines[:-1]


def _end_gcode_start(lines: List[str], last_layer: int, end_gcode: str) -> int:
    """Index of the first end-G-code line (rule 4 of `split_like_cura`)."""
    end_lines = _lines(end_gcode)
    if end_lines and len(lines) - len(end_lines) > last_layer:
        if lines[len(lines) - len(end_lines) :] == end_lines:
            return len(lines) - len(end_lines)
    for index in range(len(lines) - 1, last_layer, -1):
        if lines[index].startswith(";TIME_ELAPSED:"):
            return index + 1
    common = 0
    while (
        common < len(end_lines)
        and len(lines) - common - 1 > last_layer
        and lines[-1 - common] == end_lines[-1 - common]
    ):
        common += 1
    return len(lines) - common


def _layer_starts(chunk: str) -> bool:
    return chunk.startswith(";LAYER:") or "\n;LAYER:" in chunk


def _before_first_layer(data: List[str]) -> str:
    """The header and start G-code: everything before the first ``;LAYER:`` line."""
    text = "".join(data)
    match = re.search(r"^;LAYER:", text, re.MULTILINE)
    return text if match is None else text[: match.start()]


def _error_line(stderr: str) -> str:
    """The program's ``error: ...`` line, else its last line of output."""
    lines = [line.strip() for line in stderr.splitlines() if line.strip()]
    for line in reversed(lines):
        if line.startswith("error:"):
            return line
    return lines[-1] if lines else "(no message)"
