//! Pictures of a frame: beads and bonds in a periodic box drawn as an orthographic projection
//! (PNG or SVG), for the README's figure, the guide and a quick look at a run.
//!
//! Plain data in ([`Scene`]: positions in rc, what each bead and bond is), a file out. The
//! projection is along a [`View`]; every bead is a shaded disc and every bond a line, drawn
//! far first (the painter's algorithm, exact for spheres), the farther ones faded towards the
//! background. Crosslinks are thick lines in their channel's colour and never faded, so that
//! the network stands out. Several scenes make a strip of panels side by side at one scale.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use thiserror::Error;

/// What a drawn bead is (the solvent is never drawn).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BeadKind {
    /// A bacterium's shell bead that cannot crosslink.
    Shell,
    /// A sticky shell bead: the bacterial end of a p–b crosslink.
    Sticky,
    /// An EPS polymer bead.
    Polymer,
}

/// What a drawn bond is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BondKind {
    /// A polymer backbone bond.
    Backbone,
    /// A polymer–polymer crosslink.
    CrosslinkPp,
    /// A polymer–bacterium crosslink.
    CrosslinkPb,
}

/// A bead to draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bead {
    /// Position (rc), in or near the box `[0, L)³`.
    pub position: [f64; 3],
    /// What it is.
    pub kind: BeadKind,
}

/// A bond to draw: a straight segment between two points (rc). A bond through the periodic
/// boundary is given as two segments, one from each end towards the other's nearest image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bond {
    /// The segment's ends (rc).
    pub ends: [[f64; 3]; 2],
    /// What it is.
    pub kind: BondKind,
}

/// One frame to draw: the box `[0, L)³`, its beads and bonds, and a line of text for its corner.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Box edges (rc).
    pub box_lengths: [f64; 3],
    /// Beads.
    pub beads: Vec<Bead>,
    /// Bonds.
    pub bonds: Vec<Bond>,
    /// Text for the panel's top-left corner (the time, the crosslink counts).
    pub caption: String,
}

/// The direction the picture looks along (orthographic, so only the direction matters).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// Along −x: y to the right, z up.
    X,
    /// Along +y: x to the right, z up.
    Y,
    /// Along −z, from above: x to the right, y up.
    Z,
    /// From the −y side, 30° round the z axis and 20° above the xy plane, z up: shows depth.
    Oblique,
}

/// A view name that is none of the allowed ones.
#[derive(Debug, Error)]
#[error("unknown view {0:?}: the view is one of x, y, z or oblique")]
pub struct UnknownView(String);

impl FromStr for View {
    type Err = UnknownView;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "x" => Ok(Self::X),
            "y" => Ok(Self::Y),
            "z" => Ok(Self::Z),
            "oblique" => Ok(Self::Oblique),
            _ => Err(UnknownView(s.to_string())),
        }
    }
}

impl View {
    /// The screen's right and up directions and the direction towards the viewer: a
    /// right-handed orthonormal basis.
    fn basis(self) -> [[f64; 3]; 3] {
        let (toward, up_hint) = match self {
            Self::X => ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
            Self::Y => ([0.0, -1.0, 0.0], [0.0, 0.0, 1.0]),
            Self::Z => ([0.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
            Self::Oblique => {
                let (phi, theta) = (30f64.to_radians(), 20f64.to_radians());
                ([theta.cos() * phi.sin(), -theta.cos() * phi.cos(), theta.sin()], [0.0, 0.0, 1.0])
            }
        };
        let along = dot(up_hint, toward);
        let up = normalised(std::array::from_fn(|k| up_hint[k] - along * toward[k]));
        let right = cross(up, toward);
        [right, up, toward]
    }
}

/// A picture that could not be made.
#[derive(Debug, Error)]
pub enum RenderError {
    /// The output file's extension names no format this writes.
    #[error("{path}: the picture's format comes from the file's extension, which must be png or svg, not {ext:?}")]
    Format {
        /// The file asked for.
        path: PathBuf,
        /// Its extension.
        ext: String,
    },
    /// A panel size outside what this draws.
    #[error(
        "size {width}x{height} with {panels} panel(s): each side must be {MIN_SIDE} to {MAX_SIDE} pixels and the \
         whole picture at most {MAX_PIXELS} pixels"
    )]
    Size {
        /// Panel width (pixels).
        width: u32,
        /// Panel height (pixels).
        height: u32,
        /// Panels side by side.
        panels: usize,
    },
    /// No scene was given.
    #[error("nothing to draw: no frame given")]
    NoScene,
    /// The drawing backend failed (e.g. the file could not be written).
    #[error("{path}: {message}")]
    Draw {
        /// The file being drawn.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

/// Smallest panel side (pixels): room for the caption and the legend.
pub const MIN_SIDE: u32 = 200;
/// Largest panel side (pixels).
pub const MAX_SIDE: u32 = 16384;
/// Largest whole picture (pixels): 3 bytes each in memory while drawing a PNG.
pub const MAX_PIXELS: u64 = 1 << 28;

/// Displayed radii (rc): shell beads nearly close the shell (spacing about 0.5), polymer
/// beads a little smaller.
const SHELL_RADIUS: f64 = 0.3;
const POLYMER_RADIUS: f64 = 0.22;
/// Displayed line widths (rc) and their least widths (pixels).
const BACKBONE_WIDTH: (f64, u32) = (0.1, 1);
const CROSSLINK_WIDTH: (f64, u32) = (0.2, 3);
/// How far the farthest things fade towards the background.
const FOG: f64 = 0.55;

const BACKGROUND: RGBColor = RGBColor(255, 255, 255);
const BOX_EDGE: RGBColor = RGBColor(150, 150, 150);
const TEXT: RGBColor = RGBColor(20, 20, 20);
const SHELL: RGBColor = RGBColor(160, 166, 176);
const STICKY: RGBColor = RGBColor(240, 160, 0);
const POLYMER: RGBColor = RGBColor(40, 150, 60);

/// The colour of each crosslink channel on the picture: p–p red, p–b blue.
pub fn crosslink_colour(kind: BondKind) -> Option<(u8, u8, u8)> {
    match kind {
        BondKind::Backbone => None,
        BondKind::CrosslinkPp => Some((214, 39, 40)),
        BondKind::CrosslinkPb => Some((21, 101, 192)),
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn normalised(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt();
    a.map(|x| x / n)
}

/// `c` faded towards the background by the fraction `f`.
fn fade(c: RGBColor, f: f64) -> RGBColor {
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    RGBColor(mix(c.0, BACKGROUND.0), mix(c.1, BACKGROUND.1), mix(c.2, BACKGROUND.2))
}

/// `c` darkened to the fraction `f` of its brightness.
fn darken(c: RGBColor, f: f64) -> RGBColor {
    let d = |a: u8| (a as f64 * f).round() as u8;
    RGBColor(d(c.0), d(c.1), d(c.2))
}

/// The projection of the scenes onto a panel: screen position (pixels) and depth (rc, larger is
/// farther) of a point.
struct Projection {
    basis: [[f64; 3]; 3],
    scale: f64,
    /// Screen position of the projected origin (pixels).
    origin: (f64, f64),
    /// Depths of the box's nearest and farthest corners, for the fading.
    depth_range: (f64, f64),
}

impl Projection {
    /// The projection that fits the boxes and everything in `scenes` into a panel of `size`,
    /// with a margin and a band at the top for the caption.
    fn fit(scenes: &[Scene], view: View, size: (u32, u32)) -> Self {
        let basis = view.basis();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let mut include = |p: [f64; 3], r: f64| {
            for k in 0..2 {
                let s = dot(p, basis[k]);
                lo[k] = lo[k].min(s - r);
                hi[k] = hi[k].max(s + r);
            }
        };
        let mut depth_range = (f64::INFINITY, f64::NEG_INFINITY);
        for s in scenes {
            for c in corners(s.box_lengths) {
                include(c, 0.0);
                let d = -dot(c, basis[2]);
                depth_range = (depth_range.0.min(d), depth_range.1.max(d));
            }
            for b in &s.beads {
                if b.position.iter().all(|x| x.is_finite()) {
                    include(b.position, SHELL_RADIUS);
                }
            }
        }
        // The picture's space: below the caption band, left of the legend's column.
        let (w, h) = ((size.0.saturating_sub(legend_size(size).0).max(size.0 / 2)) as f64, size.1 as f64);
        let margin = 0.03 * w.min(h);
        let top = caption_size(size) as f64 * 1.8;
        let span = [(hi[0] - lo[0]).max(1e-9), (hi[1] - lo[1]).max(1e-9)];
        let scale = ((w - 2.0 * margin) / span[0]).min((h - 2.0 * margin - top) / span[1]).max(1e-6);
        let origin = (0.5 * w - scale * 0.5 * (lo[0] + hi[0]), top + 0.5 * (h - top) + scale * 0.5 * (lo[1] + hi[1]));
        Self { basis, scale, origin, depth_range }
    }

    fn screen(&self, p: [f64; 3]) -> (f64, f64) {
        (self.origin.0 + self.scale * dot(p, self.basis[0]), self.origin.1 - self.scale * dot(p, self.basis[1]))
    }

    fn depth(&self, p: [f64; 3]) -> f64 {
        -dot(p, self.basis[2])
    }

    /// How far a point at depth `d` fades (0 at the box's nearest corner, [`FOG`] at its farthest).
    fn fog(&self, d: f64) -> f64 {
        let (near, far) = self.depth_range;
        FOG * ((d - near) / (far - near).max(1e-9)).clamp(0.0, 1.0)
    }

    fn pixels(&self, (rc, least): (f64, u32)) -> u32 {
        ((self.scale * rc).round() as u32).max(least)
    }
}

/// The eight corners of the box `[0, L)³`.
fn corners(l: [f64; 3]) -> [[f64; 3]; 8] {
    std::array::from_fn(|k| std::array::from_fn(|a| if k >> a & 1 == 1 { l[a] } else { 0.0 }))
}

/// Caption and legend text height (pixels) on a panel of `size`.
fn caption_size(size: (u32, u32)) -> u32 {
    (size.0.min(size.1) / 36).max(10)
}

/// One thing to draw, at its depth.
enum Shape {
    Disc { centre: (i32, i32), radius: u32, colour: RGBColor },
    Line { ends: [(i32, i32); 2], width: u32, colour: RGBColor },
}

fn round(p: (f64, f64)) -> (i32, i32) {
    (p.0.round() as i32, p.1.round() as i32)
}

/// The shapes of `scene`, far first.
fn shapes(scene: &Scene, proj: &Projection) -> Vec<Shape> {
    let mut out: Vec<(f64, Shape)> = Vec::with_capacity(scene.beads.len() + scene.bonds.len());
    for b in &scene.beads {
        if !b.position.iter().all(|x| x.is_finite()) {
            continue;
        }
        let (base, r) = match b.kind {
            BeadKind::Shell => (SHELL, SHELL_RADIUS),
            BeadKind::Sticky => (STICKY, SHELL_RADIUS),
            BeadKind::Polymer => (POLYMER, POLYMER_RADIUS),
        };
        let d = proj.depth(b.position);
        let colour = fade(base, proj.fog(d));
        let radius = ((proj.scale * r).round() as u32).max(1);
        out.push((d, Shape::Disc { centre: round(proj.screen(b.position)), radius, colour }));
    }
    for b in &scene.bonds {
        if !b.ends.iter().flatten().all(|x| x.is_finite()) {
            continue;
        }
        let mid = std::array::from_fn(|k| 0.5 * (b.ends[0][k] + b.ends[1][k]));
        let d = proj.depth(mid);
        let (colour, width) = match crosslink_colour(b.kind) {
            Some((r, g, bl)) => (RGBColor(r, g, bl), proj.pixels(CROSSLINK_WIDTH)),
            None => (fade(darken(POLYMER, 0.8), proj.fog(d)), proj.pixels(BACKBONE_WIDTH)),
        };
        out.push((d, Shape::Line { ends: b.ends.map(|e| round(proj.screen(e))), width, colour }));
    }
    // Far first; a crosslink at the depth of a bead goes over it.
    out.sort_by(|a, b| b.0.total_cmp(&a.0));
    out.into_iter().map(|(_, s)| s).collect()
}

/// Draws `scenes` side by side on `root`, each in a panel of `panel` pixels.
fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    scenes: &[Scene],
    view: View,
    panel: (u32, u32),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&BACKGROUND)?;
    let proj = Projection::fit(scenes, view, panel);
    let font = ("sans-serif", caption_size(panel)).into_font().color(&TEXT);
    for (k, scene) in scenes.iter().enumerate() {
        let area = root.clone().shrink((k as u32 * panel.0, 0), panel);
        // The box's edges, under everything.
        let c = corners(scene.box_lengths);
        for a in 0..8 {
            for axis in 0..3 {
                let b = a | 1 << axis;
                if b != a {
                    let ends = vec![round(proj.screen(c[a])), round(proj.screen(c[b]))];
                    area.draw(&PathElement::new(ends, BOX_EDGE.stroke_width(1)))?;
                }
            }
        }
        for shape in shapes(scene, &proj) {
            match shape {
                Shape::Disc { centre, radius, colour } => {
                    // A rim and an off-centre highlight: a sphere, cheaply.
                    area.draw(&Circle::new(centre, radius, darken(colour, 0.78).filled()))?;
                    if radius >= 3 {
                        let off = (radius as f64 * 0.2).round() as i32;
                        let inner = (radius as f64 * 0.68).round() as u32;
                        area.draw(&Circle::new((centre.0 - off, centre.1 - off), inner, colour.filled()))?;
                    }
                }
                Shape::Line { ends, width, colour } => {
                    area.draw(&PathElement::new(ends.to_vec(), colour.stroke_width(width)))?;
                }
            }
        }
        let pad = (caption_size(panel) / 2) as i32;
        area.draw(&Text::new(scene.caption.clone(), (pad, pad), font.clone()))?;
        if k == 0 {
            legend(&area, panel)?;
        }
    }
    root.present()
}

/// The legend's entries: label, colour, and whether it is drawn as a line (else a disc).
fn legend_entries() -> [(&'static str, RGBColor, bool); 5] {
    let colour = |k: BondKind| crosslink_colour(k).map_or(POLYMER, |(r, g, b)| RGBColor(r, g, b));
    [
        ("shell bead", SHELL, false),
        ("sticky bead", STICKY, false),
        ("EPS chain", POLYMER, false),
        ("p–p crosslink", colour(BondKind::CrosslinkPp), true),
        ("p–b crosslink", colour(BondKind::CrosslinkPb), true),
    ]
}

/// The legend's width (with its margins: the column kept free for it at the right of a panel)
/// and height, in pixels.
fn legend_size(panel: (u32, u32)) -> (u32, u32) {
    let size = caption_size(panel);
    let font = ("sans-serif", size).into_font();
    let text_w = legend_entries().iter().map(|(t, _, _)| font.box_size(t).map_or(size * 8, |(w, _)| w)).max();
    let (mark, pad) = (2 * size, size / 2);
    let line_h = (size as f64 * 1.3).round() as u32;
    (mark + 5 * pad + text_w.unwrap_or(size * 8), line_h * legend_entries().len() as u32 + pad)
}

/// The legend at the top of the right-hand column of `area`.
fn legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: (u32, u32),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let size = caption_size(panel);
    let font = ("sans-serif", size).into_font().color(&TEXT);
    let (column, h) = legend_size(panel);
    let line_h = (size as f64 * 1.3).round() as i32;
    let mark = size as i32 * 2;
    let pad = (size / 2) as i32;
    let (x0, y0) = (panel.0 as i32 - column as i32 + pad, pad);
    let (x1, y1) = (panel.0 as i32 - pad, y0 + h as i32);
    area.draw(&Rectangle::new([(x0, y0), (x1, y1)], BOX_EDGE.stroke_width(1)))?;
    for (k, (label, c, is_line)) in legend_entries().into_iter().enumerate() {
        let y = y0 + pad + line_h * k as i32 + line_h / 2 - pad / 2;
        if is_line {
            area.draw(&PathElement::new(vec![(x0 + pad, y), (x0 + pad + mark, y)], c.stroke_width(3)))?;
        } else {
            area.draw(&Circle::new((x0 + pad + mark / 2, y), (size / 3).max(2), c.filled()))?;
        }
        area.draw(&Text::new(label, (x0 + 2 * pad + mark, y - size as i32 / 2), font.clone()))?;
    }
    Ok(())
}

/// Checks a panel size for `panels` panels side by side.
fn check_size(panel: (u32, u32), panels: usize) -> Result<(), RenderError> {
    let ok_side = |s: u32| (MIN_SIDE..=MAX_SIDE).contains(&s);
    let pixels = panel.0 as u64 * panel.1 as u64 * panels as u64;
    let width = panel.0 as u64 * panels as u64;
    if ok_side(panel.0) && ok_side(panel.1) && pixels <= MAX_PIXELS && width <= u32::MAX as u64 {
        Ok(())
    } else {
        Err(RenderError::Size { width: panel.0, height: panel.1, panels })
    }
}

/// Draws `scenes` side by side, each a panel of `panel` = (width, height) pixels, looking along
/// `view`, into `path`: a PNG or an SVG by its extension, written whole or not at all (drawn
/// to a temporary file, then renamed).
pub fn write(path: &Path, scenes: &[Scene], view: View, panel: (u32, u32)) -> Result<(), RenderError> {
    if scenes.is_empty() {
        return Err(RenderError::NoScene);
    }
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if ext != "png" && ext != "svg" {
        return Err(RenderError::Format { path: path.to_path_buf(), ext });
    }
    check_size(panel, scenes.len())?;
    crate::font::ensure_font();
    let size = (panel.0 * scenes.len() as u32, panel.1);
    let tmp = path.with_extension(format!("tmp.{ext}"));
    let fail = |message: String| RenderError::Draw { path: path.to_path_buf(), message };
    let drawn = if ext == "png" {
        draw(&BitMapBackend::new(&tmp, size).into_drawing_area(), scenes, view, panel).map_err(|e| e.to_string())
    } else {
        draw(&SVGBackend::new(&tmp, size).into_drawing_area(), scenes, view, panel).map_err(|e| e.to_string())
    };
    if let Err(e) = drawn {
        let _ = std::fs::remove_file(&tmp);
        return Err(fail(e));
    }
    std::fs::rename(&tmp, path).map_err(|e| fail(format!("renaming {}: {e}", tmp.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    const L: f64 = 8.0;

    /// A scene with a short chain along x in the middle of the box, a sticky and a plain shell
    /// bead, and the given crosslinks.
    fn scene(bonds: Vec<Bond>) -> Scene {
        let mut beads: Vec<Bead> =
            (0..4).map(|k| Bead { position: [2.0 + 0.7 * k as f64, 4.0, 4.0], kind: BeadKind::Polymer }).collect();
        beads.push(Bead { position: [6.0, 4.0, 6.5], kind: BeadKind::Sticky });
        beads.push(Bead { position: [6.5, 4.0, 6.5], kind: BeadKind::Shell });
        Scene { box_lengths: [L; 3], beads, bonds, caption: "t = 1 τ0".into() }
    }

    /// The RGB pixels of `scenes` drawn as a PNG would be.
    fn pixels(scenes: &[Scene], view: View, panel: (u32, u32)) -> Vec<u8> {
        crate::font::ensure_font();
        let size = (panel.0 * scenes.len() as u32, panel.1);
        let mut buf = vec![0u8; 3 * size.0 as usize * size.1 as usize];
        draw(&BitMapBackend::with_buffer(&mut buf, size).into_drawing_area(), scenes, view, panel).unwrap();
        buf
    }

    fn temp(name: &str) -> PathBuf {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
        std::env::temp_dir().join(format!("biofilm-render-{}-{nanos}-{name}", std::process::id()))
    }

    /// Pixels of exactly `rgb` along the middle of the segment `a`–`b` (the inner 60 %).
    fn coloured_along(buf: &[u8], width: u32, proj: &Projection, a: [f64; 3], b: [f64; 3], rgb: (u8, u8, u8)) -> usize {
        (0..=20)
            .filter(|&k| {
                let t = 0.2 + 0.6 * k as f64 / 20.0;
                let (x, y) = round(proj.screen(std::array::from_fn(|i| a[i] + t * (b[i] - a[i]))));
                let o = 3 * (y as usize * width as usize + x as usize);
                (buf[o], buf[o + 1], buf[o + 2]) == rgb
            })
            .count()
    }

    #[test]
    fn a_png_has_the_requested_size_and_a_strip_is_panels_wide() {
        for (panels, (w, h)) in [(1, (321, 207)), (3, (240, 200))] {
            let path = temp("size.png");
            write(&path, &vec![scene(Vec::new()); panels], View::Oblique, (w, h)).unwrap();
            let bytes = std::fs::read(&path).unwrap();
            std::fs::remove_file(&path).unwrap();
            assert_eq!(&bytes[1..4], b"PNG");
            let be = |o: usize| u32::from_be_bytes(bytes[o..o + 4].try_into().unwrap());
            assert_eq!((be(16), be(20)), (w * panels as u32, h), "IHDR width and height");
        }
    }

    #[test]
    fn a_crosslink_colours_its_segment_in_its_channels_colour() {
        // A p–p crosslink from polymer bead 1 up to z = 6 and a p–b one from bead 3 to the
        // sticky bead, both in front (y = 4 is the beads' plane, the crosslinks nearer at y = 3).
        let pp = Bond { ends: [[2.7, 3.0, 4.0], [2.7, 3.0, 6.0]], kind: BondKind::CrosslinkPp };
        let pb = Bond { ends: [[4.1, 3.0, 4.0], [6.0, 3.0, 6.5]], kind: BondKind::CrosslinkPb };
        let panel = (400, 300);
        let with = scene(vec![pp, pb]);
        let buf = pixels(std::slice::from_ref(&with), View::Y, panel);
        let proj = Projection::fit(std::slice::from_ref(&with), View::Y, panel);
        let pp_rgb = crosslink_colour(BondKind::CrosslinkPp).unwrap();
        let pb_rgb = crosslink_colour(BondKind::CrosslinkPb).unwrap();
        assert_eq!(coloured_along(&buf, panel.0, &proj, pp.ends[0], pp.ends[1], pp_rgb), 21);
        assert_eq!(coloured_along(&buf, panel.0, &proj, pb.ends[0], pb.ends[1], pb_rgb), 21);
        // Without the p–p crosslink its segment has none of its colour, and no pixel anywhere has it.
        let without = scene(vec![pb]);
        let buf = pixels(std::slice::from_ref(&without), View::Y, panel);
        assert_eq!(coloured_along(&buf, panel.0, &proj, pp.ends[0], pp.ends[1], pp_rgb), 0);
        // Left of the legend's column, which shows both colours.
        let picture = (panel.0 - legend_size(panel).0) as usize;
        let has = |rgb: (u8, u8, u8)| {
            buf.chunks_exact(3).enumerate().any(|(k, p)| k % panel.0 as usize <= picture && (p[0], p[1], p[2]) == rgb)
        };
        assert!(!has(pp_rgb), "a p–p pixel without a p–p crosslink");
        assert!(has(pb_rgb));
    }

    #[test]
    fn a_crosslink_behind_a_nearer_bead_is_hidden_there() {
        // Looking along −z from above: a p–p crosslink at z = 1 under a polymer bead at z = 4.
        let under = Bond { ends: [[2.0, 4.0, 1.0], [3.4, 4.0, 1.0]], kind: BondKind::CrosslinkPp };
        let panel = (400, 400);
        let s = scene(vec![under]);
        let buf = pixels(std::slice::from_ref(&s), View::Z, panel);
        let proj = Projection::fit(std::slice::from_ref(&s), View::Z, panel);
        let (x, y) = round(proj.screen([2.7, 4.0, 1.0]));
        let o = 3 * (y as usize * panel.0 as usize + x as usize);
        let rgb = crosslink_colour(BondKind::CrosslinkPp).unwrap();
        assert_ne!((buf[o], buf[o + 1], buf[o + 2]), rgb, "the bead at (2.7, 4, 4) is in front");
        assert!(buf.chunks_exact(3).any(|p| (p[0], p[1], p[2]) == rgb), "the crosslink shows beside the beads");
    }

    #[test]
    fn an_svg_holds_the_beads_the_bonds_and_the_text() {
        let pp = Bond { ends: [[2.7, 3.0, 4.0], [2.7, 3.0, 6.0]], kind: BondKind::CrosslinkPp };
        let path = temp("scene.svg");
        write(&path, &[scene(vec![pp])], View::X, (500, 400)).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert!(svg.trim_start().starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{svg:.200}");
        assert!(svg.contains(r#"width="500""#) && svg.contains(r#"height="400""#));
        // 6 beads, two discs each, and the legend's 3 discs.
        assert_eq!(svg.matches("<circle").count(), 15);
        let (r, g, b) = crosslink_colour(BondKind::CrosslinkPp).unwrap();
        assert!(svg.to_uppercase().contains(&format!("#{r:02X}{g:02X}{b:02X}")), "the p–p colour");
        assert!(svg.contains("t = 1 τ0") && svg.contains("p–b crosslink"));
        assert_eq!(svg.matches('<').count(), svg.matches('>').count());
    }

    #[test]
    fn bad_requests_are_errors_naming_what_is_allowed() {
        let e = write(Path::new("/tmp/x.jpg"), &[scene(Vec::new())], View::Y, (400, 300)).unwrap_err();
        assert!(e.to_string().contains("must be png or svg, not \"jpg\""), "{e}");
        let e = write(Path::new("/tmp/x.png"), &[], View::Y, (400, 300)).unwrap_err();
        assert!(e.to_string().contains("no frame"), "{e}");
        let e = write(Path::new("/tmp/x.png"), &[scene(Vec::new())], View::Y, (40, 300)).unwrap_err();
        assert!(e.to_string().contains("size 40x300") && e.to_string().contains("200 to 16384"), "{e}");
        let e = "w".parse::<View>().unwrap_err();
        assert_eq!(e.to_string(), "unknown view \"w\": the view is one of x, y, z or oblique");
        assert_eq!("oblique".parse::<View>().unwrap(), View::Oblique);
    }

    #[test]
    fn views_are_right_handed_orthonormal_bases() {
        for v in [View::X, View::Y, View::Z, View::Oblique] {
            let [r, u, t] = v.basis();
            for (a, b) in [(r, u), (u, t), (t, r)] {
                assert!(dot(a, b).abs() < 1e-12);
            }
            let c = cross(r, u);
            assert!((0..3).all(|k| (c[k] - t[k]).abs() < 1e-12), "{v:?}");
        }
    }
}
