//! A study's `report.md`: its runs grouped by variant (means ± sd over the
//! seeds), each family's table of errors against its finest member, observed
//! orders of convergence and the speed/error front (`study.rs` runs them).
use crate::calibration::CalibrationStore;
use crate::study::Variant;
use crate::study_dimension::DimensionRuns;
use crate::study_front::{plot_front, FrontPoint, QUANTITIES};
use rockcut_proto::RunSummary;
use std::fmt::Write as _;
use std::path::Path;

/// One finished run and what the report compares.
pub(crate) struct Run {
    pub variant: Variant,
    pub summary: RunSummary,
}

/// The runs of one variant over its seeds.
pub(crate) struct Group<'a> {
    pub variant: &'a Variant,
    pub runs: Vec<&'a RunSummary>,
}

impl Group<'_> {
    /// Each metric's mean over the seeds and its sample standard deviation
    /// (the ensembles' statistics, so a report and an ensemble job agree).
    pub(crate) fn metrics(&self) -> Vec<(String, f64, f64)> {
        let all: Vec<Vec<(String, f64)>> = self.runs.iter().map(|s| metrics(s)).collect();
        (0..all[0].len())
            .map(|k| {
                let xs: Vec<f64> = all.iter().map(|m| m[k].1).collect();
                let s = crate::ensemble::stats::describe(&xs);
                (all[0][k].0.clone(), s.mean, s.sd)
            })
            .collect()
    }

    pub(crate) fn mean_of(&self, f: impl Fn(&RunSummary) -> f64) -> f64 {
        self.runs.iter().map(|s| f(s)).sum::<f64>() / self.runs.len() as f64
    }
}

/// The runs grouped by variant, in the order the variants were first run.
pub(crate) fn groups(runs: &[Run]) -> Vec<Group<'_>> {
    let mut out: Vec<Group> = Vec::new();
    for r in runs {
        match out
            .iter_mut()
            .find(|g| g.variant.family == r.variant.family && g.variant.name == r.variant.name)
        {
            Some(g) => g.runs.push(&r.summary),
            None => out.push(Group {
                variant: &r.variant,
                runs: vec![&r.summary],
            }),
        }
    }
    out
}

/// The quantities compared: mean and peak of each natural force component of the
/// first tool, and the damaged volume.
fn metrics(s: &RunSummary) -> Vec<(String, f64)> {
    let mut m = Vec::new();
    if let Some(t) = s.tools.first() {
        let (axes, mean, peak) = match &t.natural {
            Some(n) => (n.axes.clone(), n.mean_force_n, n.peak_force_n),
            None => (
                ["x".into(), "y".into(), "z".into()],
                t.mean_force_n,
                t.peak_force_n,
            ),
        };
        for k in 0..3 {
            m.push((format!("mean {} force (N)", axes[k]), mean[k]));
        }
        for k in 0..3 {
            m.push((format!("peak {} force (N)", axes[k]), peak[k]));
        }
    }
    m.push(("damaged volume (m³)".into(), s.damaged_volume_m3));
    m
}

fn rel_error(x: f64, reference: f64) -> f64 {
    if reference == 0.0 {
        if x == 0.0 {
            0.0
        } else {
            f64::INFINITY
        }
    } else {
        ((x - reference) / reference).abs()
    }
}

/// Observed order of convergence from three levels h, r h, r² h:
/// p = ln(|f₃ − f₂| / |f₂ − f₁|) / ln r, where f₁ is the finest.
fn observed_order(f: [f64; 3], ratio: f64) -> Option<f64> {
    let (d21, d32) = ((f[1] - f[0]).abs(), (f[2] - f[1]).abs());
    if d21 > 0.0 && d32 > 0.0 && ratio > 1.0 {
        Some((d32 / d21).ln() / ratio.ln())
    } else {
        None
    }
}

/// The reference of a family: its finest member (smallest radii, smallest step, DEM).
fn reference<'a, 'b>(groups: &'b [Group<'a>], family: &str) -> Option<&'b Group<'a>> {
    groups
        .iter()
        .filter(|g| g.variant.family == family)
        .min_by(|a, b| a.variant.level.total_cmp(&b.variant.level))
}

pub(crate) fn report(
    scenario_path: &Path,
    runs: &[Run],
    (seeds, threads): (u64, usize),
    out: &Path,
    store: &CalibrationStore,
) -> Result<String, String> {
    let groups = groups(runs);
    let mut md = String::new();
    write_header(&mut md, scenario_path, &groups, (seeds, threads), out);
    let mut front: Vec<FrontPoint> = Vec::new();
    let mut families: Vec<&str> = groups.iter().map(|g| g.variant.family).collect();
    families.dedup();
    for fam in &families {
        if *fam == crate::study_dimension::FAMILY {
            let dims: Vec<DimensionRuns> = groups
                .iter()
                .filter(|g| g.variant.family == *fam)
                .map(|g| DimensionRuns {
                    variant: g.variant,
                    runs: g.runs.clone(),
                })
                .collect();
            let (section, points) = crate::study_dimension::section(&dims, store)?;
            md.push_str(&section);
            front.extend(points);
            continue;
        }
        write_family(&mut md, &mut front, &groups, fam, seeds);
    }
    write_walls(&mut md, &groups);
    plot_front(&front, &out.join("front.png"))?;
    write_front_section(&mut md, &front);
    Ok(md)
}

/// Each variant's wall time per seed, with the threads each run stepped most
/// of its steps on (the run's thread checks may take one instead of those
/// asked): speed comparisons are per seed pair, on the threads actually used.
fn write_walls(md: &mut String, groups: &[Group]) {
    let _ = writeln!(
        md,
        "## Wall times per seed\n\n| variant | wall (s) per seed (threads stepped on) |\n|---|---|"
    );
    for g in groups {
        let walls: Vec<String> = g
            .runs
            .iter()
            .map(|s| match s.stepping_threads {
                0 => format!("{:.1}", s.wall_time_s),
                t => format!("{:.1} ({t})", s.wall_time_s),
            })
            .collect();
        let _ = writeln!(md, "| {} | {} |", g.variant.label, walls.join(" / "));
    }
    let _ = writeln!(md);
}

/// The report's title, the command that made it (with the thread count its
/// wall times ran on) and, with seeds, how the values over seeds read.
fn write_header(
    md: &mut String,
    scenario_path: &Path,
    groups: &[Group],
    (seeds, threads): (u64, usize),
    out: &Path,
) {
    let _ = writeln!(md, "# Study of `{}`\n", scenario_path.display());
    let _ = writeln!(
        md,
        "Generated by `rockcut-server study {} --vary {}{} --threads {threads} --out {}` (rockcut {}). \
         Each family is compared with its finest member (marked *ref*); errors are \
         relative, |x − x_ref| / |x_ref|. Wall times are those each run recorded \
         (with `--reuse`, possibly in an earlier invocation on a differently loaded machine).\n",
        scenario_path.display(),
        {
            let mut f: Vec<&str> = groups.iter().map(|g| g.variant.family).collect();
            f.dedup();
            f.join(",")
        },
        if seeds > 1 {
            format!(" --seeds {seeds}")
        } else {
            String::new()
        },
        out.display(),
        env!("CARGO_PKG_VERSION")
    );
    if seeds > 1 {
        let _ = writeln!(
            md,
            "Every variant ran with {seeds} packing seeds (the scenario's seed and the next \
             {}). Values are means over the seeds ± the sample standard deviation; wall \
             times are means; errors compare means. A difference smaller than about \
             2 sd/√{seeds} of the two variants is within the seed-to-seed scatter.\n",
            seeds - 1
        );
    }
}

/// One family's section: its table against the reference, its points of the
/// front, and for resolution and time step the observed order.
fn write_family(
    md: &mut String,
    front: &mut Vec<FrontPoint>,
    groups: &[Group],
    fam: &'static str,
    seeds: u64,
) {
    let Some(reference) = reference(groups, fam) else {
        return;
    };
    let ref_metrics = reference.metrics();
    let _ = writeln!(md, "## Family `{fam}`\n");
    write_table_head(md, &ref_metrics, seeds);
    for g in groups.iter().filter(|g| g.variant.family == fam) {
        let is_ref = std::ptr::eq(g, reference);
        let m = write_table_row(md, g, is_ref, &ref_metrics, seeds);
        if !is_ref {
            push_front_points(front, g, fam, &m, &ref_metrics);
        }
    }
    let _ = writeln!(md);
    if fam == "resolution" || fam == "dt" {
        write_observed_order(md, groups, fam, &ref_metrics);
    }
}

fn write_table_head(md: &mut String, ref_metrics: &[(String, f64, f64)], seeds: u64) {
    let mut head = if seeds > 1 {
        "| variant | particles (seed 1) | steps (seed 1) | dt (s) (seed 1) | wall (s) |"
    } else {
        "| variant | particles | steps | dt (s) | wall (s) |"
    }
    .to_string();
    let mut rule = "|---|---|---|---|---|".to_string();
    for (name, _, _) in ref_metrics {
        let _ = write!(head, " {name} | err |");
        rule.push_str("---|---|");
    }
    let _ = writeln!(md, "{head}\n{rule}");
}

/// One variant's row; returns its metrics (mean, sd over the seeds).
fn write_table_row(
    md: &mut String,
    g: &Group,
    is_ref: bool,
    ref_metrics: &[(String, f64, f64)],
    seeds: u64,
) -> Vec<(String, f64, f64)> {
    let s = g.runs[0];
    let _ = write!(
        md,
        "| {}{} | {} | {} | {:.3e} | {:.1} |",
        g.variant.label,
        if is_ref { " *ref*" } else { "" },
        s.particles,
        s.steps,
        s.time_step_s,
        g.mean_of(|s| s.wall_time_s)
    );
    let m = g.metrics();
    for ((_, x, sd), (_, x_ref, _)) in m.iter().zip(ref_metrics) {
        let value = if seeds > 1 {
            format!("{x:.4e} ± {sd:.2e}")
        } else {
            format!("{x:.4e}")
        };
        let _ = write!(md, " {value} | {:.1} % |", 100.0 * rel_error(*x, *x_ref));
    }
    let _ = writeln!(md);
    m
}

/// The front: errors of the mean and the peak of the largest reference
/// component, and of the damaged volume.
fn push_front_points(
    front: &mut Vec<FrontPoint>,
    g: &Group,
    fam: &'static str,
    m: &[(String, f64, f64)],
    ref_metrics: &[(String, f64, f64)],
) {
    let k = (0..3)
        .max_by(|&a, &b| ref_metrics[a].1.abs().total_cmp(&ref_metrics[b].1.abs()))
        .unwrap_or(0);
    let d = m.len() - 1;
    for (q, j) in [(0, k), (1, k + 3), (2, d)] {
        front.push(FrontPoint {
            family: fam,
            label: g.variant.label.clone(),
            quantity: q,
            wall_s: g.mean_of(|s| s.wall_time_s),
            error: rel_error(m[j].1, ref_metrics[j].1),
        });
    }
}

/// The observed order of convergence of a family of three levels.
fn write_observed_order(
    md: &mut String,
    groups: &[Group],
    fam: &str,
    ref_metrics: &[(String, f64, f64)],
) {
    let mut fam_groups: Vec<&Group> = groups.iter().filter(|g| g.variant.family == fam).collect();
    fam_groups.sort_by(|a, b| a.variant.level.total_cmp(&b.variant.level));
    if fam_groups.len() != 3 {
        return;
    }
    let h: Vec<f64> = fam_groups
        .iter()
        .map(|g| {
            if fam == "dt" {
                g.runs[0].time_step_s
            } else {
                g.variant.level
            }
        })
        .collect();
    let ratio = (h[1] / h[0] + h[2] / h[1]) / 2.0;
    let _ = writeln!(
        md,
        "Observed order of convergence (levels in ratio {ratio:.3}; p = ln(|f₃ − f₂| / |f₂ − f₁|) / ln r, \
         meaningful only when the differences shrink monotonically):\n"
    );
    for (k, (name, _, _)) in ref_metrics.iter().enumerate().take(3) {
        let f = [0, 1, 2].map(|j| fam_groups[j].metrics()[k].1);
        let order = match observed_order(f, ratio) {
            Some(p) if (f[2] - f[1]).abs() > (f[1] - f[0]).abs() => format!("p = {p:.2}"),
            Some(p) => format!("p = {p:.2} (differences do not shrink: no asymptotic order)"),
            None => "no order (equal values)".into(),
        };
        let _ = writeln!(
            md,
            "- {name}: {:.4e}, {:.4e}, {:.4e} → {order}",
            f[0], f[1], f[2]
        );
    }
    let _ = writeln!(md);
}

/// The front picture and the list of its points.
fn write_front_section(md: &mut String, front: &[FrontPoint]) {
    let _ = writeln!(
        md,
        "## Speed against error\n\n![front](front.png)\n\n`front.png`: x = wall time (log₁₀ s), \
         y = relative error (log₁₀) of the mean (circle) and the peak (triangle) of the largest force component and of the damaged volume (cross); red = resolution, \
         blue = time step, green = model, magenta = graded, orange = dimension (2D against the 3D force over the tip width); each point is labelled with its variant. The points are:\n"
    );
    for p in front {
        let what = QUANTITIES[p.quantity];
        let _ = writeln!(
            md,
            "- {} {}, {what}: {:.1} s, {:.2} %",
            p.family,
            p.label,
            p.wall_s,
            100.0 * p.error
        );
    }
    let _ = writeln!(md);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observed_order_of_a_second_order_sequence_is_two() {
        // f(h) = 1 + h²: levels h = 1, 2, 4.
        let f = [1.0 + 1.0, 1.0 + 4.0, 1.0 + 16.0];
        assert!((observed_order(f, 2.0).unwrap() - 2.0).abs() < 1e-12);
    }

    /// The header repeats the command, thread count included: wall times
    /// are only comparable at the threads they ran on.
    #[test]
    fn the_header_names_the_seeds_and_threads_it_ran_with() {
        let mut md = String::new();
        let (scenario, out) = (Path::new("s.json"), Path::new("OUT"));
        write_header(&mut md, scenario, &[], (4, 2), out);
        assert!(
            md.contains("`rockcut-server study s.json --vary  --seeds 4 --threads 2 --out OUT`"),
            "{md}"
        );
    }

    /// Each run's wall time and the threads it stepped on, in seed order.
    #[test]
    fn the_wall_times_are_listed_per_seed_with_their_threads() {
        let variant = Variant {
            family: "model",
            name: "model-hybrid".into(),
            level: 1.0,
            label: "hybrid".into(),
            scenario: serde_json::Value::Null,
        };
        let runs =
            [(30.25, 2), (41.0, 1), (12.5, 0)].map(|(wall_time_s, stepping_threads)| RunSummary {
                wall_time_s,
                stepping_threads,
                ..RunSummary::default()
            });
        let group = Group {
            variant: &variant,
            runs: runs.iter().collect(),
        };
        let mut md = String::new();
        write_walls(&mut md, &[group]);
        assert!(
            md.contains("| hybrid | 30.2 (2) / 41.0 (1) / 12.5 |"),
            "{md}"
        );
    }
}
