//! `gonio plot` as a user runs it: PNGs of scans, a model and files of a virtual fabric, read
//! back pixel by pixel.

use gonio_core::component::Component;
use gonio_core::ttree::{Rank, TensorTree};
use gonio_core::xml::{
    BsdfData, BsdfDocument, DataBlock, Material, WavelengthData, write_bsdf_xml,
};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn gonio(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(args)
        .output()
        .expect("run gonio")
}

fn ok(out: &Output) -> String {
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gonio-plot-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

struct Image {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

impl Image {
    fn read(path: &Path) -> Image {
        let f = std::io::BufReader::new(std::fs::File::open(path).unwrap());
        let mut dec = png::Decoder::new(f).read_info().unwrap();
        let mut buf = vec![0; dec.output_buffer_size().unwrap()];
        let info = dec.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        buf.truncate(info.buffer_size());
        Image {
            width: info.width,
            height: info.height,
            rgb: buf,
        }
    }
    fn at(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y * self.width + x) as usize;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

/// (title, centre x, centre y, radius) of each panel, from the command's report.
fn panels(stdout: &str) -> Vec<(String, f64, f64, f64)> {
    stdout
        .lines()
        .filter_map(|l| {
            let rest = l.strip_prefix("panel \"")?;
            let (title, rest) = rest.split_once("\": disk centre ")?;
            let nums: Vec<f64> = rest
                .replace("px, radius", "")
                .replace("px", "")
                .split_whitespace()
                .map(|s| s.parse().unwrap())
                .collect();
            Some((title.to_string(), nums[0], nums[1], nums[2]))
        })
        .collect()
}

fn luminance(c: [u8; 3]) -> f64 {
    0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64
}

/// The disk coordinates of the brightest non-white pixel of a panel (white: grid lines).
fn brightest(img: &Image, (cx, cy, r): (f64, f64, f64)) -> (f64, f64) {
    let mut best = (-1.0, (0.0, 0.0));
    for y in (cy - r) as u32..(cy + r) as u32 {
        for x in (cx - r) as u32..(cx + r) as u32 {
            let (u, v) = ((x as f64 + 0.5 - cx) / r, (cy - y as f64 - 0.5) / r);
            if u * u + v * v > 0.97 {
                continue;
            }
            let c = img.at(x, y);
            if c == [255, 255, 255] {
                continue;
            }
            let l = luminance(c);
            if l > best.0 {
                best = (l, (u, v));
            }
        }
    }
    best.1
}

#[test]
fn the_through_peak_is_brightest_at_the_through_direction_in_every_panel() {
    let dir = scratch("peak");
    let files = gonio_tests::fabric_scan_files(
        &dir,
        &[Component::InteriorToExterior, Component::InteriorReflection],
    );
    let model = dir.join("fabric.gmod");
    let mut args = vec!["fit"];
    args.extend(files.iter().map(String::as_str));
    args.extend(["-o", model.to_str().unwrap()]);
    ok(&gonio(&args));
    let xml = dir.join("fabric.xml");
    ok(&gonio(&[
        "klems",
        model.to_str().unwrap(),
        "-o",
        xml.to_str().unwrap(),
    ]));

    let png_path = dir.join("hemisphere.png");
    let mut args = vec![
        "plot",
        "hemisphere",
        "--theta",
        "30",
        "--phi",
        "0",
        "--component",
        "tf",
        "--model",
        model.to_str().unwrap(),
        "--file",
        xml.to_str().unwrap(),
        "-o",
        png_path.to_str().unwrap(),
        "--scans",
    ];
    args.extend(files.iter().map(String::as_str));
    let text = ok(&gonio(&args));
    let img = Image::read(&png_path);
    let p = panels(&text);
    assert_eq!(p.len(), 3, "{text}");
    assert!(
        p[0].0.starts_with("measured") && p[1].0 == "model" && p[2].0.starts_with("fabric.xml")
    );
    assert!(text.contains(&format!("{} x {} px", img.width, img.height)));
    // Three disks of 320 px side by side, a colour bar, titles.
    assert!(img.width >= 3 * 320 && img.height >= 320);
    // Incident (30, 0) on the front: the through direction leaves at theta 150, phi 180,
    // i.e. x = -sin 30 = -0.5, y = 0 on the disk.
    for (title, cx, cy, r) in &p {
        let (u, v) = brightest(&img, (*cx, *cy, *r));
        // Klems patches are about 13 deg wide; the others resolve the 2-deg beam.
        let tol = if title.starts_with("fabric") {
            0.15
        } else {
            0.05
        };
        assert!(
            (u + 0.5).abs() < tol && v.abs() < tol,
            "{title}: brightest at ({u:.3}, {v:.3})"
        );
    }
    // One colour scale: the peak of the model and the measurement reach the top colour, the
    // Klems patch (the peak averaged over a patch) stays below it.
    let top = |k: usize| {
        let (cx, cy, r) = (p[k].1, p[k].2, p[k].3);
        let (u, v) = brightest(&img, (cx, cy, r));
        luminance(img.at((cx + u * r) as u32, (cy - v * r) as u32))
    };
    assert!(top(2) < top(1));

    // Totals of the file against the model and the scans.
    let totals = dir.join("totals.png");
    let text = ok(&gonio(&[
        "plot",
        "totals",
        "--file",
        xml.to_str().unwrap(),
        "--model",
        model.to_str().unwrap(),
        "--component",
        "tf",
        "-o",
        totals.to_str().unwrap(),
    ]));
    let img = Image::read(&totals);
    assert!(text.contains(&format!("{} x {} px", img.width, img.height)));
    let count = |c: [u8; 3]| {
        (0..img.height)
            .flat_map(|y| (0..img.width).map(move |x| (x, y)))
            .filter(|&(x, y)| img.at(x, y) == c)
            .count()
    };
    // File dots (blue), the model's line (orange) and the scans' squares (red) are all drawn.
    assert!(count([31, 119, 180]) > 50);
    assert!(count([255, 127, 14]) > 200);
    assert!(count([214, 39, 40]) > 6 * 20);

    // Wrong side and missing inputs are refused with a reason.
    let out = gonio(&[
        "plot",
        "hemisphere",
        "--theta",
        "150",
        "--component",
        "tf",
        "--model",
        model.to_str().unwrap(),
        "-o",
        png_path.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("lit from the room side"));
    let out = gonio(&[
        "plot",
        "totals",
        "--file",
        xml.to_str().unwrap(),
        "--phi",
        "NaN",
        "-o",
        totals.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(3), "an error, not a panic");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_lambertian_file_gives_a_uniform_disk() {
    let dir = scratch("lambert");
    let c = Component::ExteriorToInterior;
    let doc = BsdfDocument {
        comments: vec![],
        window_element_type: "System".into(),
        material: Material {
            name: "Lambertian diffuser".into(),
            ..Material::default()
        },
        geometry: None,
        data: BsdfData::TensorTree {
            rank: Rank::Three,
            spectra: vec![WavelengthData::visible(vec![DataBlock::tree(
                c,
                TensorTree::constant(Rank::Three, 0.4 / std::f64::consts::PI),
            )])],
        },
        extra: vec![],
    };
    let xml = dir.join("lambert.xml");
    let mut f = std::fs::File::create(&xml).unwrap();
    write_bsdf_xml(&doc, &mut f).unwrap();
    drop(f);
    let png_path = dir.join("lambert.png");
    let text = ok(&gonio(&[
        "plot",
        "hemisphere",
        "--theta",
        "140",
        "--phi",
        "90",
        "--component",
        "tb",
        "--file",
        xml.to_str().unwrap(),
        "-o",
        png_path.to_str().unwrap(),
    ]));
    let img = Image::read(&png_path);
    let p = panels(&text);
    assert_eq!(p.len(), 1);
    let (_, cx, cy, r) = p[0].clone();
    let mut colours = std::collections::HashMap::new();
    for y in (cy - r) as u32..(cy + r) as u32 {
        for x in (cx - r) as u32..(cx + r) as u32 {
            let (u, v) = ((x as f64 + 0.5 - cx) / r, (cy - y as f64 - 0.5) / r);
            if u * u + v * v < 0.95 {
                *colours.entry(img.at(x, y)).or_insert(0usize) += 1;
            }
        }
    }
    // One colour (the top of the scale) and the white grid lines, nothing else.
    let mut by_count: Vec<([u8; 3], usize)> = colours.into_iter().collect();
    by_count.sort_by_key(|e| std::cmp::Reverse(e.1));
    assert_eq!(by_count[0].0, [253, 231, 37], "{by_count:?}");
    assert!(
        by_count.iter().skip(1).all(|(c, _)| *c == [255, 255, 255]),
        "{:?}",
        &by_count[..by_count.len().min(4)]
    );
    assert!(by_count[0].1 as f64 > 0.9 * std::f64::consts::PI * r * r * 0.95);
    // The DSF of a Lambertian file falls off as cos theta: centre bright, rim dark.
    let dsf = dir.join("lambert-dsf.png");
    let text = ok(&gonio(&[
        "plot",
        "hemisphere",
        "--theta",
        "140",
        "--component",
        "tb",
        "--file",
        xml.to_str().unwrap(),
        "--dsf",
        "--decades",
        "1",
        "-o",
        dsf.to_str().unwrap(),
    ]));
    let img = Image::read(&dsf);
    let (_, cx, cy, r) = panels(&text)[0].clone();
    let centre = luminance(img.at((cx + 0.1 * r) as u32, (cy + 0.1 * r) as u32));
    let rim = luminance(img.at((cx + 0.95 * r) as u32, (cy + 0.1 * r) as u32));
    assert!(centre > rim + 50.0, "{centre} {rim}");
    let _ = std::fs::remove_dir_all(&dir);
}
