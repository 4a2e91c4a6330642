//! `biofilm render`: a picture of a trajectory frame, or a strip of frames over time, through
//! [`biofilm_model::render`] and [`biofilm_analysis::render`].

use anyhow::Result;
use biofilm_analysis::render::View;
use biofilm_model::render::Trajectory;
use clap::Args;
use std::path::PathBuf;

/// Arguments of `biofilm render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Run directory (its trajectory.gsd is drawn) or a GSD file.
    input: PathBuf,
    /// Frame to draw, from 0; negative counts from the end (-1, the default, is the last).
    #[arg(long, allow_negative_numbers = true, conflicts_with = "strip")]
    frame: Option<i64>,
    /// Direction to look along: x, y, z or oblique (from the −y side, turned and raised).
    #[arg(long, default_value = "oblique")]
    view: View,
    /// Size of the picture (of each panel of a strip) in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "1200x900", value_parser = parse_size)]
    size: (u32, u32),
    /// Output file, PNG or SVG by its extension (default INPUT's directory/render-frameN.png,
    /// or render-stripK.png).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Draw K frames evenly spaced over the trajectory, first to last, side by side at one scale.
    #[arg(long, value_name = "K")]
    strip: Option<usize>,
}

/// `WIDTHxHEIGHT` as pixel counts.
fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("size {s:?}: expected WIDTHxHEIGHT in pixels, such as 1200x900");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    Ok((w.trim().parse().map_err(|_| bad())?, h.trim().parse().map_err(|_| bad())?))
}

/// Runs `biofilm render` and prints the path of the picture.
pub fn run(args: &RenderArgs) -> Result<()> {
    let trajectory = Trajectory::open(&args.input)?;
    let (frames, name) = match args.strip {
        Some(k) => (trajectory.evenly_spaced(k)?, format!("render-strip{k}.png")),
        None => {
            let f = trajectory.frame_index(args.frame.unwrap_or(-1))?;
            (vec![f], format!("render-frame{f}.png"))
        }
    };
    let out = match &args.out {
        Some(out) => out.clone(),
        None => trajectory.path().parent().map_or_else(|| PathBuf::from(&name), |d| d.join(&name)),
    };
    let scenes = frames.iter().map(|&f| trajectory.scene(f)).collect::<Result<Vec<_>>>()?;
    biofilm_analysis::render::write(&out, &scenes, args.view, args.size)?;
    println!("{}", out.display());
    Ok(())
}
