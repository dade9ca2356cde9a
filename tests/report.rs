//! `report.html` in a real browser: the bundled cap is designed once, its page is opened in
//! headless Chromium for every view, and the pictures are checked for real content (shapes
//! drawn, the distance colours spread over the legend, curves inside the plate outline).
//! The page reports its own state on `<html>`: `data-ready` (the view drawn), `data-errors`
//! (script errors, `console.error` calls and requests its Content-Security-Policy refused)
//! and `data-box` (where the view's canvas is), which `--dump-dom` shows. Also
//! `shrink-morph report DIR` (the same bytes again, and a refusal that writes nothing) and the
//! page `post-process --out-dir` writes.

mod common;
use common::{shrink_morph, temp_dir};

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The window of every screenshot (CSS pixels; headless Chromium draws at ratio 1).
const WINDOW: (usize, usize) = (1200, 800);

/// The bundled cap's design directory, designed once for every test of this file.
fn design() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let out = temp_dir("report").join("cap.morph");
        let target = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/meshes/cap.obj");
        let (code, _, err) = shrink_morph(&[
            "design",
            target.to_str().unwrap(),
            "--out-dir",
            out.to_str().unwrap(),
            "--no-robustness",
            "--quiet",
        ]);
        assert_eq!(code, 0, "{err}");
        out
    })
}

/// Chromium's executable; without it the test fails and says how to install it.
fn chromium() -> PathBuf {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .flat_map(|dir| ["chromium", "chromium-browser"].map(|name| dir.join(name)))
        .find(|p| p.is_file())
        .expect("chromium is not installed: run `bash .ci/install-test-deps` (CI does)")
}

/// Runs headless Chromium on `page#fragment` with `mode` (`--dump-dom` or
/// `--screenshot=FILE`) in the profile folder `profile`; its stdout. Fails after 60 s.
fn run_chromium(page: &Path, fragment: &str, mode: &str, profile: &Path) -> String {
    let url = format!("file://{}#{fragment}", page.display());
    // A file, not a pipe: a DOM dump is larger than a pipe holds while we wait.
    let stdout_path = profile.join("stdout.txt");
    let mut child = Command::new(chromium())
        .args([
            "--headless",
            "--disable-gpu",
            "--no-sandbox",
            "--no-first-run",
            "--hide-scrollbars",
            "--disable-dev-shm-usage",
            &format!("--user-data-dir={}", profile.join("profile").display()),
            &format!("--window-size={},{}", WINDOW.0, WINDOW.1),
            "--virtual-time-budget=10000",
            mode,
            &url,
        ])
        .stdout(std::fs::File::create(&stdout_path).unwrap())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("chromium did not finish within 60 s on {url}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "chromium failed on {url}");
    std::fs::read_to_string(&stdout_path).unwrap()
}

/// An attribute of the page's `<html>` element in a DOM dump.
fn html_attribute(dom: &str, name: &str) -> Option<String> {
    let start = dom.find("<html")?;
    let tag = &dom[start..start + dom[start..].find('>')?];
    let key = format!(" {name}=\"");
    let value = &tag[tag.find(&key)? + key.len()..];
    Some(value[..value.find('"')?].to_string())
}

/// A box `x0,y0,x1,y1` of the page, in pixels.
fn parse_box(text: &str) -> [usize; 4] {
    let v: Vec<usize> = text
        .split(',')
        .map(|s| s.parse::<f64>().unwrap().max(0.0) as usize)
        .collect();
    [v[0], v[1], v[2].min(WINDOW.0), v[3].min(WINDOW.1)]
}

/// The page opened at `fragment`: the DOM dump, checked for the ready flag of `view` and no
/// error, and a screenshot kept as `<design>/screenshots/<name>.png`.
fn open(fragment: &str, view: &str, name: &str) -> (String, Picture) {
    let page = design().join("report.html");
    let shots = design().join("screenshots");
    std::fs::create_dir_all(&shots).unwrap();
    let profile = temp_dir(&format!("report-chromium-{name}"));
    let dom = run_chromium(&page, fragment, "--dump-dom", &profile);
    assert_eq!(html_attribute(&dom, "data-ready").as_deref(), Some(view));
    let errors = dom
        .find("<ul id=\"errors\"")
        .map(|i| &dom[i..i + dom[i..].find("</ul>").unwrap_or(0)]);
    assert_eq!(
        html_attribute(&dom, "data-errors").as_deref(),
        Some("0"),
        "the page logged errors: {errors:?}"
    );
    let shot = shots.join(format!("{name}.png"));
    run_chromium(
        &page,
        fragment,
        &format!("--screenshot={}", shot.display()),
        &profile,
    );
    println!("screenshot of {fragment}: {}", shot.display());
    let _ = std::fs::remove_dir_all(&profile);
    (dom, Picture::read(&shot))
}

/// An RGB picture.
struct Picture {
    width: usize,
    rgb: Vec<[u8; 3]>,
}

impl Picture {
    fn read(path: &Path) -> Picture {
        let mut decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
        decoder.set_transformations(png::Transformations::normalize_to_color8());
        let mut reader = decoder.read_info().unwrap();
        let mut bytes = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut bytes).unwrap();
        let channels = info.color_type.samples();
        assert!(channels >= 3, "{:?}", info.color_type);
        let rgb = bytes[..info.buffer_size()]
            .chunks(channels)
            .map(|p| [p[0], p[1], p[2]])
            .collect();
        assert_eq!(info.width as usize, WINDOW.0);
        Picture {
            width: info.width as usize,
            rgb,
        }
    }

    /// The pixels of the box `[x0, y0, x1, y1]`.
    fn pixels(&self, b: [usize; 4]) -> impl Iterator<Item = [u8; 3]> + '_ {
        (b[1]..b[3]).flat_map(move |y| (b[0]..b[2]).map(move |x| self.rgb[y * self.width + x]))
    }
}

/// A pixel of some colour, neither grey nor white nor black.
fn colourful(p: &[u8; 3]) -> bool {
    let (max, min) = (*p.iter().max().unwrap(), *p.iter().min().unwrap());
    max - min > 60
}

/// The pixel's hue in 12 bins of 30°.
fn hue_bin(p: &[u8; 3]) -> usize {
    let [r, g, b] = p.map(f64::from);
    let hue = (3f64.sqrt() * (g - b)).atan2(2.0 * r - g - b).to_degrees();
    ((hue.rem_euclid(360.0) / 30.0) as usize).min(11)
}

/// The canvas of the view in the screenshot: `data-box` of the DOM dump, down to the
/// picture's bottom. Only its height differs between the two runs: a DOM dump's viewport is
/// the window less the browser's bars, a screenshot's the whole window.
fn canvas_box(dom: &str, picture: &Picture) -> [usize; 4] {
    let b = parse_box(&html_attribute(dom, "data-box").unwrap());
    [b[0], b[1], b[2], picture.rgb.len() / picture.width]
}

/// The bounding box of the plate outline's black pixels in `within` (the view draws nothing
/// else pure black).
fn outline_box(picture: &Picture, within: [usize; 4]) -> [usize; 4] {
    let mut b = [usize::MAX, usize::MAX, 0, 0];
    for y in within[1]..within[3] {
        for x in within[0]..within[2] {
            if picture.rgb[y * picture.width + x].iter().all(|&c| c <= 8) {
                b = [b[0].min(x), b[1].min(y), b[2].max(x + 1), b[3].max(y + 1)];
            }
        }
    }
    assert!(
        b[2] > b[0] && b[3] > b[1],
        "no plate outline in the picture"
    );
    b
}

fn area(b: [usize; 4]) -> usize {
    (b[2] - b[0]) * (b[3] - b[1])
}

#[test]
fn the_report_draws_the_target_and_the_prediction_coloured_by_distance() {
    let (dom, picture) = open("view=shape", "shape", "shape");
    let canvas = canvas_box(&dom, &picture);
    let middle = (canvas[0] + canvas[2]) / 2;
    let left = [canvas[0], canvas[1], middle - 1, canvas[3]];
    let right = [middle + 1, canvas[1], canvas[2], canvas[3]];
    let drawn = picture
        .pixels(left)
        .filter(|p| p.iter().any(|&c| c < 235))
        .count();
    assert!(
        drawn > area(left) / 20,
        "the target is missing: {drawn} pixels"
    );
    let coloured: Vec<[u8; 3]> = picture.pixels(right).filter(colourful).collect();
    assert!(
        coloured.len() > area(right) / 20,
        "the prediction is missing: {} pixels",
        coloured.len()
    );
    // The distance colours, blue (on target) to red (farthest), show several hues.
    let mut bins = [0usize; 12];
    for p in &coloured {
        bins[hue_bin(p)] += 1;
    }
    let hues = bins.iter().filter(|&&n| n * 400 > coloured.len()).count();
    assert!(
        hues >= 3,
        "the distance colours span only {hues} hues: {bins:?}"
    );
}

#[test]
fn the_report_draws_a_layer_s_curves_inside_the_plate() {
    let (dom, picture) = open("view=layer&layer=3", "layer", "layer-3");
    assert!(
        dom.contains("layer 3 of 10"),
        "the fragment did not pick layer 3"
    );
    let canvas = canvas_box(&dom, &picture);
    let plate = outline_box(&picture, canvas);
    let inside = picture.pixels(plate).filter(colourful).count();
    assert!(
        inside > area(plate) / 8,
        "too few curve pixels inside the plate: {inside} of {}",
        area(plate)
    );
    let in_canvas = picture.pixels(canvas).filter(colourful).count();
    assert!(
        in_canvas.saturating_sub(inside) < inside / 50,
        "curve pixels outside the plate: {}",
        in_canvas.saturating_sub(inside)
    );
}

#[test]
fn the_report_draws_the_plate_fields_and_the_numbers() {
    let (dom, picture) = open("view=plate", "plate", "plate");
    let canvas = canvas_box(&dom, &picture);
    let coloured = picture.pixels(canvas).filter(colourful).count();
    assert!(coloured > area(canvas) / 25, "{coloured} field pixels");
    let (dom, _) = open("view=numbers", "numbers", "numbers");
    // The summary and the command line that reproduces the design.
    assert!(dom.contains("Gauss-Newton steps") && dom.contains("--out-dir"));
}

#[test]
fn the_report_command_rebuilds_the_same_page() {
    let page = design().join("report.html");
    let written = std::fs::read(&page).unwrap();
    assert!(
        written.len() < 10_000_000,
        "{} bytes for the cap",
        written.len()
    );
    let (code, _, err) = shrink_morph(&["report", design().to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        std::fs::read(&page).unwrap() == written,
        "report DIR wrote other bytes"
    );
}

#[test]
fn the_report_command_refuses_a_directory_without_paths_json() {
    let dir = temp_dir("report-no-paths").join("cap.morph");
    std::fs::create_dir_all(&dir).unwrap();
    for name in [
        "plate.json",
        "report.json",
        "target.obj",
        "simulated.obj",
        "simulated_initial.obj",
    ] {
        std::fs::copy(design().join(name), dir.join(name)).unwrap();
    }
    let (code, _, err) = shrink_morph(&["report", dir.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    let lines: Vec<&str> = err.lines().collect();
    assert!(
        lines.len() == 1 && lines[0].starts_with("error: ") && lines[0].contains("paths.json"),
        "{err}"
    );
    assert!(!dir.join("report.html").exists());
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 5);
}

#[test]
fn post_process_with_an_out_dir_writes_the_report_too() {
    let dir = temp_dir("report-post-process");
    let gcode = dir.join("plate.gcode");
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    std::fs::copy(
        fixtures.join("prusaslicer_plate_marlin.pybgcode.gcode"),
        &gcode,
    )
    .unwrap();
    let target = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/meshes/cap.obj");
    let out = dir.join("out");
    let (code, _, err) = shrink_morph(&[
        "post-process",
        "--target",
        target.to_str().unwrap(),
        "--no-cache",
        "--no-robustness",
        "--out-dir",
        out.to_str().unwrap(),
        "--quiet",
        gcode.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let written = std::fs::read(out.join("report.html")).unwrap();
    let (code, _, err) = shrink_morph(&["report", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read(out.join("report.html")).unwrap() == written);
}
