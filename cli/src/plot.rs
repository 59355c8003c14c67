//! `macrpo plot`: learning curves of one or more runs from their `metrics.csv`: the evaluation
//! mean with a band of one standard deviation, one colour and legend entry per run, x in
//! iterations or env steps, and a thin vertical line in the run's colour where a curriculum
//! stage begins (its evaluations score that stage's settings, often not the file's own), dashed
//! where a ramped stage reaches its own settings. PNG or SVG by the output's extension, drawn
//! with `plotters`.

use crate::run::{StageTracker, read_metrics};
use anyhow::{Context, Result, bail};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// The x axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum XAxis {
    /// Training iterations.
    Iterations,
    /// Env steps collected.
    EnvSteps,
}

/// One run's curve.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// Legend label (the run directory's name).
    pub label: String,
    /// (x, mean, std) per evaluated iteration.
    pub points: Vec<(f64, f64, f64)>,
    /// x of the first row of each curriculum stage after the first (none: one stage).
    pub stage_starts: Vec<f64>,
    /// x of the first row of each ramped stage (`ramp_iterations` in the run's scenario.toml)
    /// on the stage's own settings: the evaluations from its start to here scored settings on
    /// the way to them. `checkpoints/best` counts a stage's evaluations from here on.
    pub ramp_ends: Vec<f64>,
}

/// Reads the evaluated iterations of `run_dir/metrics.csv`.
pub fn curve(run_dir: &Path, x: XAxis) -> Result<Curve> {
    let rows = read_metrics(&run_dir.join("metrics.csv"))?;
    let col = match x {
        XAxis::Iterations => "iteration",
        XAxis::EnvSteps => "env_steps",
    };
    let points: Vec<(f64, f64, f64)> = rows
        .iter()
        .filter_map(|r| {
            let (xv, m) = (*r.get(col)?, *r.get("eval_mean")?);
            let s = r.get("eval_std").copied().filter(|s| s.is_finite()).unwrap_or(0.0);
            (xv.is_finite() && m.is_finite()).then_some((xv, m, s))
        })
        .collect();
    if points.is_empty() {
        bail!("{}: no evaluated iteration in metrics.csv", run_dir.display());
    }
    let mut stages = StageTracker::of_run(run_dir)?;
    let (mut stage_starts, mut ramp_ends) = (Vec::new(), Vec::new());
    for r in &rows {
        let at = stages.place(r);
        let Some(&xv) = r.get(col) else { continue };
        if at.starts_stage {
            stage_starts.push(xv);
        }
        if at.ends_ramp {
            ramp_ends.push(xv);
        }
    }
    let label = run_dir.file_name().and_then(|n| n.to_str()).unwrap_or("run").to_string();
    Ok(Curve { label, points, stage_starts, ramp_ends })
}

/// Loads a TrueType font for labels (plotters draws text with `ab_glyph` and has no font of its
/// own): `MACRPO_FONT` if set, else the first of the usual system fonts.
fn load_font() -> Result<()> {
    let mut candidates: Vec<PathBuf> = std::env::var_os("MACRPO_FONT").map(PathBuf::from).into_iter().collect();
    for p in [
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/TTF/DejaVuSans.ttf",
        "/usr/share/fonts/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
        "/usr/share/fonts/liberation-sans/LiberationSans-Regular.ttf",
        "/System/Library/Fonts/Supplemental/Arial.ttf",
        "/Library/Fonts/Arial.ttf",
        "C:\\Windows\\Fonts\\arial.ttf",
    ] {
        candidates.push(PathBuf::from(p));
    }
    for path in &candidates {
        if let Ok(bytes) = std::fs::read(path) {
            // plotters keeps registered fonts for the life of the process.
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return Ok(());
            }
        }
    }
    bail!(
        "no TrueType font found for the plot's labels (tried {}); install one (Debian: apt install fonts-dejavu-core) or set MACRPO_FONT=/path/to/font.ttf",
        candidates.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    )
}

/// Curves of at most this many points get a marker on each.
const MARKED_POINTS: usize = 30;

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    curves: &[Curve],
    x: XAxis,
    caption: &str,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("drawing: {e}"))?;
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for c in curves {
        for &(xv, m, s) in &c.points {
            x0 = x0.min(xv);
            x1 = x1.max(xv);
            y0 = y0.min(m - s);
            y1 = y1.max(m + s);
        }
    }
    if x1 <= x0 {
        // One point (or one x): it stands in the middle of the chart.
        (x0, x1) = (x0 - 1.0, x0 + 1.0);
    }
    let pad = if y1 > y0 { (y1 - y0) * 0.05 } else { (y0.abs() * 0.05).max(1.0) };
    let xlabel = match x {
        XAxis::Iterations => "iteration",
        XAxis::EnvSteps => "env steps",
    };
    let err = |e: &dyn std::fmt::Display| anyhow::anyhow!("drawing: {e}");
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc("score")
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .map_err(|e| err(&e))?;
    for (i, c) in curves.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        let band: Vec<(f64, f64)> =
            c.points.iter().map(|p| (p.0, p.1 + p.2)).chain(c.points.iter().rev().map(|p| (p.0, p.1 - p.2))).collect();
        chart.draw_series(std::iter::once(Polygon::new(band, colour.mix(0.2).filled()))).map_err(|e| err(&e))?;
        for &sx in &c.stage_starts {
            let line = PathElement::new(vec![(sx, y0 - pad), (sx, y1 + pad)], colour.mix(0.6).stroke_width(1));
            chart.draw_series(std::iter::once(line)).map_err(|e| err(&e))?;
        }
        for &rx in &c.ramp_ends {
            let ends = [(rx, y0 - pad), (rx, y1 + pad)];
            let line = plotters::element::DashedPathElement::new(ends, 6, 4, colour.mix(0.6).stroke_width(1));
            chart.draw_series(std::iter::once(line)).map_err(|e| err(&e))?;
        }
        chart
            .draw_series(LineSeries::new(c.points.iter().map(|p| (p.0, p.1)), colour.stroke_width(2)))
            .map_err(|e| err(&e))?
            .label(c.label.clone())
            .legend(move |(lx, ly)| PathElement::new(vec![(lx, ly), (lx + 18, ly)], colour.stroke_width(2)));
        // A line needs two points: few points are marked too, so that one evaluation shows.
        if c.points.len() <= MARKED_POINTS {
            let marks = c.points.iter().map(|p| Circle::new((p.0, p.1), 4, colour.filled()));
            chart.draw_series(marks).map_err(|e| err(&e))?;
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// Plots the runs' curves into `out` (`.png` or `.svg`), `width x height` pixels.
pub fn plot(runs: &[PathBuf], out: &Path, x: XAxis, size: (u32, u32)) -> Result<()> {
    if runs.is_empty() {
        bail!("give at least one run directory");
    }
    let curves = runs.iter().map(|r| curve(r, x)).collect::<Result<Vec<_>>>()?;
    draw_curves(&curves, out, x, size, "evaluation score (mean ± std over episodes)")
}

/// Draws `curves` (each a mean with a band of one std) into `out` (`.png` or `.svg`).
pub fn draw_curves(curves: &[Curve], out: &Path, x: XAxis, size: (u32, u32), caption: &str) -> Result<()> {
    load_font()?;
    match out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("png") => draw(BitMapBackend::new(out, size).into_drawing_area(), curves, x, caption),
        Some("svg") => draw(SVGBackend::new(out, size).into_drawing_area(), curves, x, caption),
        _ => bail!("{}: the output must end in .png or .svg", out.display()),
    }
    .with_context(|| format!("writing {}", out.display()))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A run of one evaluated iteration draws that point as a marker (a line of one point
    /// draws nothing), in the middle of the chart.
    #[test]
    fn one_evaluation_is_drawn_as_a_marker() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("metrics.csv"),
            "iteration,env_steps,eval_episodes,eval_mean,eval_std,stage\n1,10,4,-5,0,0\n",
        )
        .unwrap();
        let c = curve(dir.path(), XAxis::Iterations).unwrap();
        assert_eq!(c.points, vec![(1.0, -5.0, 0.0)]);
        let out = dir.path().join("one.svg");
        draw_curves(&[c], &out, XAxis::Iterations, (400, 300), "test").unwrap();
        let svg = std::fs::read_to_string(&out).unwrap();
        assert_eq!(svg.matches("<circle").count(), 1, "{svg}");
    }

    #[test]
    fn a_curve_marks_where_each_curriculum_stage_begins() {
        let dir = tempfile::tempdir().unwrap();
        let rows = "iteration,env_steps,eval_episodes,eval_mean,eval_std,stage\n\
                    1,10,4,-5,1,0\n2,20,4,-4,1,0\n3,30,0,,,1\n4,40,4,-3,1,1\n5,50,4,-2,1,2\n";
        std::fs::write(dir.path().join("metrics.csv"), rows).unwrap();
        let c = curve(dir.path(), XAxis::Iterations).unwrap();
        // Stage 1 begins at iteration 3 (a row without an evaluation), stage 2 at 5.
        assert_eq!(c.stage_starts, vec![3.0, 5.0]);
        assert_eq!(c.points.len(), 4);
        assert_eq!(curve(dir.path(), XAxis::EnvSteps).unwrap().stage_starts, vec![30.0, 50.0]);
        // Without the run's scenario.toml (older runs), no stage is known to ramp.
        assert!(c.ramp_ends.is_empty());
        let out = dir.path().join("c.svg");
        draw_curves(&[c], &out, XAxis::Iterations, (400, 300), "test").unwrap();
        assert!(std::fs::read_to_string(&out).unwrap().contains("<polyline"));
    }

    #[test]
    fn a_curve_marks_where_a_ramped_stage_reaches_its_own_settings() {
        let dir = tempfile::tempdir().unwrap();
        // Stage 1 begins at iteration 3 and ramps over 3 iterations (3, 4, 5): its own
        // settings from iteration 5 on, the first evaluation `checkpoints/best` counts. Stage 2
        // ramps over 4 but ends after 2 iterations, so it never gets there.
        let rows = "iteration,env_steps,eval_episodes,eval_mean,eval_std,stage\n\
                    1,10,4,-5,1,0\n2,20,4,-4,1,0\n3,30,4,-4,1,1\n4,40,4,-3,1,1\n5,50,4,-2,1,1\n\
                    6,60,4,-2,1,1\n7,70,4,-2,1,2\n8,80,4,-2,1,2\n";
        std::fs::write(dir.path().join("metrics.csv"), rows).unwrap();
        let scenario = "[env]\nkind = \"navigation\"\n[[curriculum]]\nname = \"a\"\npromote = { after_iterations = 2 }\n\
                        [[curriculum]]\nname = \"b\"\nramp_iterations = 3\npromote = { after_iterations = 4 }\n\
                        [[curriculum]]\nname = \"c\"\nramp_iterations = 4\n";
        std::fs::write(dir.path().join("scenario.toml"), scenario).unwrap();
        let c = curve(dir.path(), XAxis::Iterations).unwrap();
        assert_eq!((c.stage_starts.clone(), c.ramp_ends.clone()), (vec![3.0, 7.0], vec![5.0]));
        assert_eq!(curve(dir.path(), XAxis::EnvSteps).unwrap().ramp_ends, vec![50.0]);
        let out = dir.path().join("c.svg");
        draw_curves(&[c], &out, XAxis::Iterations, (400, 300), "test").unwrap();
        assert!(std::fs::read_to_string(&out).unwrap().contains("<polyline"));
        // A scenario.toml that does not parse is named.
        std::fs::write(dir.path().join("scenario.toml"), "[[curriculum]\n").unwrap();
        let e = format!("{:#}", curve(dir.path(), XAxis::Iterations).unwrap_err());
        assert!(e.contains("scenario.toml:1"), "{e}");
    }
}
