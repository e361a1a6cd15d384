//! How far each particle may move before the Verlet list and the tool
//! candidates may be stale.
//!
//! The lists hold every pair within the skin, so they stay valid while no two
//! particles have together closed a gap of `skin`, and no particle and tool
//! surface a gap of `skin` either. The plain rule gives every particle half
//! the skin: the lists go stale once the fastest particle could have moved
//! `skin / 2`. In a cut that particle is a fragment thrown off at tens of m/s
//! through empty space, and it alone sets the rebuild rate (every ~30 steps
//! in the small pick at 65–106 m/s).
//!
//! An isolated particle — nothing within a gap g > skin of it, other particle
//! or tool — may move `g / 2` instead: for any pair not in the list, with gap
//! G ≥ max(skin, g_i, g_j), the two allowances add up to at most
//! (max(skin, g_i) + max(skin, g_j)) / 2 ≤ G. Its speed then counts
//! `skin / g` times in the travel bound ([`travel_scales`]), which leaves the
//! bound of every other particle, and the tool rule
//! (particle travel + tool travel ≤ skin), as they were.
//!
//! Only when the lists are rebuilt is anything computed; the results do not
//! change (the lists still hold every pair that touches before the next
//! rebuild), only how often they are rebuilt.
use crate::neighbors::CellGrid;
use crate::particles::{Motion, Particles};
use crate::tools::Tool;

/// Squared speed weights (skin / allowed gap)², one per particle (1 for all
/// but the isolated ones, and 0 for a ring tool's spheres, whose path the tool
/// travel counts), from the lists just built: `pairs` the Verlet pairs within
/// the skin, `grid` the cell grid they came from. A prescribed particle's
/// speed counts like a free one's.
pub fn travel_scales(
    p: &Particles,
    grid: &CellGrid,
    pairs: &[(u32, u32)],
    tools: &[Tool],
    skin: f64,
) -> Vec<f64> {
    let n = p.len();
    let mut paired = vec![false; n];
    for &(i, j) in pairs {
        paired[i as usize] = true;
        paired[j as usize] = true;
    }
    let mut scale2 = vec![1.0; n];
    for i in 0..n {
        // A particle with a pair, or one on a prescribed path, keeps half the skin.
        if paired[i] || p.motion[i] != Motion::Free {
            continue;
        }
        let gap = particle_gap(p, grid, i).min(tool_gap(p, tools, i));
        if gap > skin {
            let s = skin / gap;
            scale2[i] = s * s;
        }
    }
    // A ring tool's spheres move with the tool: their path is the tool travel.
    for ring in tools.iter().filter_map(|t| t.ring.as_ref()) {
        for &m in &ring.members {
            scale2[m as usize] = 0.0;
        }
    }
    scale2
}

/// A lower bound of particle i's gap (centre distance less both radii) to
/// every other active particle, m. The cells within two widths of it are
/// searched; any particle outside them has a centre more than two widths away.
fn particle_gap(p: &Particles, grid: &CellGrid, i: usize) -> f64 {
    let (x, r) = (p.pos[i], p.radius[i]);
    let reach = 2.0 * grid.cell;
    let mut gap = reach - r - p.max_radius();
    let half = crate::particles::Vec3::repeat(reach);
    grid.for_each_in_box(&(x - half), &(x + half), |j| {
        let j = j as usize;
        if j != i {
            gap = gap.min((p.pos[j] - x).norm() - r - p.radius[j]);
        }
    });
    gap
}

/// A lower bound of particle i's gap to every tool's surface, m.
fn tool_gap(p: &Particles, tools: &[Tool], i: usize) -> f64 {
    let (x, r) = (p.pos[i], p.radius[i]);
    tools
        .iter()
        .map(|t| t.distance_at_least(&x) - r)
        .fold(f64::INFINITY, f64::min)
}
