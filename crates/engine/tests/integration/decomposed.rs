//! Domain decomposition ([`Decomposed`]) against the one-process [`Simulation`], with the
//! ranks as threads ([`ThreadComm`]; the same code runs over MPI with the feature `mpi`).
//!
//! - Solvent, polymer (chains of 100 that cross the domain faces) and polymer with two rigid
//!   rods (one cut by the domain faces, one across the periodic corner, one bonded to a chain
//!   bead), on 1, 2, 3, 4 and 8
//!   ranks (grids 2x1x1, 1x1x3, 2x2x1, 2x2x2: one and both neighbours the same rank, edges
//!   and corners): after 100 steps every position and velocity equals the one-process run's
//!   within 1e-9, and T and P agree to 1e-9 relative. The forces are summed in another order
//!   on each rank, so the trajectories differ by round-off grown over 100 steps (~1e-13).
//! - The same with an excluded-volume core in each rod pushing the fluid inside it out.
//! - Over 40 τ0 (trajectories parted), T and P on 3 ranks within errors of one process.
//! - For a fixed grid, bit-identical on one and two threads per rank.
//! - Momentum is conserved to round-off across migrations.
//! - What is not decomposed (a lagged dissipative velocity, λ ≠ ½) is refused with an error
//!   naming the setting; the Shardlow sweeps and bond substeps are in `decomposed_integrators.rs`.

use crate::common;

use biofilm_engine::domain::{Comm, Decomposed, RankGrid, ThreadComm};
use biofilm_engine::setup::FluidSpec;
use biofilm_engine::{Core, DpdForce, Particles, Settings, Simulation, SimulationState, System};

/// A fluid settled for 1 τ0 in one process, with its pair force and the step reached.
fn settled(spec: FluidSpec) -> (System, DpdForce, u64) {
    settled_system(spec.build().unwrap())
}

/// The polymer solution of edge 12 with two rigid rods of length 6 (80 beads each): one
/// across the middle of the box, where the grids cut it, one across the periodic corner, and
/// a bond from a chain bead to a rod bead.
fn with_rods() -> (System, DpdForce) {
    let (mut sys, dpd) = FluidSpec::polymer(12.0, 5).build().unwrap();
    common::add_shells(&mut sys, &[[6.0, 6.0, 6.0], [0.3, 11.6, 0.4]], 1.0, 4.0, 80, 1).unwrap();
    let bead = sys.bodies[0].members[0];
    common::bond_to_nearest_free(&mut sys, bead, 0).unwrap();
    sys.thermalize(1.0, 5);
    (sys, dpd)
}

fn settled_system((sys, dpd): (System, DpdForce)) -> (System, DpdForce, u64) {
    let mut sim = Simulation::new(sys, dpd, settings(1)).unwrap();
    sim.run(100).unwrap();
    let step = sim.step();
    let (sys, dpd, _) = sim.into_parts();
    (sys, dpd, step)
}

fn settings(threads: usize) -> Settings {
    Settings { threads, seed: 11, ..Settings::default() }
}

/// Runs `steps` on `n` ranks (grid `grid`, or chosen) with `threads` each; returns the gathered
/// particles, T and P at the end, and the rebuild count.
fn decomposed_run(
    sys: &System,
    dpd: &DpdForce,
    step: u64,
    n: usize,
    grid: Option<&str>,
    threads: usize,
    steps: u64,
) -> (Particles, f64, f64, u64) {
    let grid = grid.map(|g| RankGrid::parse(g).unwrap());
    let mut out = ThreadComm::run(n, |comm: &dyn Comm| {
        let mut d = Decomposed::new(comm, sys, dpd.clone(), settings(threads), grid, step).unwrap();
        if let Some(g) = grid {
            assert_eq!(d.grid(), g);
        }
        d.run(steps).unwrap();
        let th = d.thermo();
        (d.gather(), th.temperature, th.pressure(), d.rebuilds())
    });
    out.swap_remove(0)
}

fn check_against_one_process((sys, dpd, step): (System, DpdForce, u64)) {
    let mut one = Simulation::new_at(sys.clone(), dpd.clone(), settings(1), step).unwrap();
    one.run(100).unwrap();
    let th = one.thermo();
    for (n, grid) in [(1, None), (2, Some("2x1x1")), (3, None), (4, Some("2x2x1")), (8, Some("2x2x2"))] {
        let (p, t, pr, rebuilds) = decomposed_run(&sys, &dpd, step, n, grid, 1, 100);
        let (dr, dv) = common::largest_difference(&sys, &p, &one.system.particles);
        eprintln!("{n} ranks {grid:?}: |Δr| ≤ {dr:.1e}, |Δv| ≤ {dv:.1e}, {rebuilds} rebuilds");
        assert!(rebuilds > 3, "the run crossed several rebuilds (migrations): {rebuilds}");
        assert!(dr < 1e-9 && dv < 1e-9, "{n} ranks: |Δr| = {dr:e}, |Δv| = {dv:e}");
        assert!((t / th.temperature - 1.0).abs() < 1e-9, "T {t} against {}", th.temperature);
        assert!((pr / th.pressure() - 1.0).abs() < 1e-9, "P {pr} against {}", th.pressure());
    }
}

#[test]
fn solvent_matches_one_process() {
    check_against_one_process(settled(FluidSpec::solvent(12.0, 3)));
}

#[test]
fn polymer_matches_one_process() {
    let spec = FluidSpec::polymer(12.0, 5);
    let (sys, _) = spec.build().unwrap();
    assert!(sys.bonds.len() > 400, "chains of 100 that cross domain faces: {} bonds", sys.bonds.len());
    check_against_one_process(settled(spec));
}

#[test]
fn rigid_rods_across_domains_match_one_process() {
    check_against_one_process(settled_system(with_rods()));
}

#[test]
fn cores_pushing_beads_out_across_domains_match_one_process() {
    // The rods of `with_rods` were put into a fluid that fills their insides; with an
    // excluded-volume core on each axis (the shell's radius, a gentle wall so that beads are
    // still leaving over the compared steps), the fluid is pushed out through the shells on
    // every rank that owns it, and the rods take the reaction summed over the ranks.
    let (mut sys, dpd) = with_rods();
    for (b, (c, axis)) in
        sys.bodies.iter_mut().zip([([6.0, 6.0, 6.0], [0.0, 0.0, 1.0]), ([0.3, 11.6, 0.4], [1.0, 0.0, 0.0])])
    {
        let ends = [-2.0, 2.0].map(|s| b.offset_in_body(std::array::from_fn(|k| c[k] + s * axis[k])));
        b.core = Some(Core::new(ends, 1.0, 0.5, 20.0).unwrap());
    }
    let start = Simulation::new(sys.clone(), dpd.clone(), settings(1)).unwrap().thermo();
    assert!(start.energies.core > 10.0, "beads inside the cores at the start: U = {}", start.energies.core);
    check_against_one_process((sys, dpd, 0));
}

#[test]
fn threads_per_rank_do_not_change_the_run() {
    let (sys, dpd, step) = settled(FluidSpec::polymer(12.0, 7));
    let (a, ..) = decomposed_run(&sys, &dpd, step, 4, Some("2x1x2"), 1, 60);
    let (b, ..) = decomposed_run(&sys, &dpd, step, 4, Some("2x1x2"), 2, 60);
    assert_eq!(a.pos, b.pos);
    assert_eq!(a.vel, b.vel);
    assert_eq!(a.image, b.image);
}

#[test]
fn momentum_is_conserved_across_migrations() {
    let (sys, dpd, step) = settled_system(with_rods());
    let out = ThreadComm::run(3, |comm: &dyn Comm| {
        let mut d = Decomposed::new(comm, &sys, dpd.clone(), settings(1), None, step).unwrap();
        let before = d.momentum();
        d.run(300).unwrap();
        (before, d.momentum(), d.rebuilds())
    });
    let (before, after, rebuilds) = out[0];
    assert!(rebuilds > 10, "{rebuilds}");
    for k in 0..3 {
        assert!((after[k] - before[k]).abs() < 1e-10, "momentum {before:?} → {after:?}");
    }
}

#[test]
fn what_is_not_decomposed_is_refused() {
    let (sys, dpd) = FluidSpec::solvent(8.0, 1).build().unwrap();
    let errors = ThreadComm::run(2, |comm: &dyn Comm| {
        let lagged = Settings { lambda: 0.65, ..settings(1) };
        let e1 = Decomposed::new(comm, &sys, dpd.clone(), lagged, None, 0).err().unwrap().to_string();
        let e2 = Decomposed::new(comm, &sys, dpd.clone(), settings(1), RankGrid::parse("1x1x3").ok(), 0)
            .err()
            .unwrap()
            .to_string();
        let e3 = Decomposed::new(comm, &sys, dpd.clone(), settings(1), RankGrid::parse("1x1x2").ok(), 0)
            .map(|d| d.grid().dims)
            .unwrap();
        (e1, e2, e3)
    });
    let (e1, e2, e3) = &errors[0];
    assert!(e1.contains("lambda"), "{e1}");
    assert!(e2.contains("ranks-grid") && e2.contains("(2)"), "{e2}");
    assert_eq!(*e3, [1, 1, 2]);
}

/// A run stopped on 2 ranks continues on 2 ranks bit for bit, on 3 ranks and in one process
/// within round-off, from its state written to JSON and read back.
#[test]
fn a_state_from_two_ranks_resumes_on_three_and_in_one_process() {
    let (sys, dpd, step) = settled_system(with_rods());
    let states = ThreadComm::run(2, |comm: &dyn Comm| {
        let mut d = Decomposed::new(comm, &sys, dpd.clone(), settings(1), None, step).unwrap();
        d.run(50).unwrap();
        let state = serde_json::to_string(&d.state().unwrap()).unwrap();
        d.run(50).unwrap();
        (state, d.gather())
    });
    let (state, whole) = states.into_iter().next().unwrap();
    let read = || serde_json::from_str::<SimulationState>(&state).unwrap();
    for n in [2, 3] {
        let mut out = ThreadComm::run(n, |comm: &dyn Comm| {
            let mut d = Decomposed::from_state(comm, read(), dpd.clone(), settings(1), None).unwrap();
            d.run(50).unwrap();
            d.gather()
        });
        let resumed = out.swap_remove(0);
        let (dr, dv) = common::largest_difference(&sys, &resumed, &whole);
        eprintln!("resumed on {n} ranks: |Δr| ≤ {dr:.1e}, |Δv| ≤ {dv:.1e}");
        if n == 2 {
            assert_eq!((resumed.pos, resumed.vel), (whole.pos.clone(), whole.vel.clone()), "same ranks: bit for bit");
        } else {
            assert!(dr < 1e-9 && dv < 1e-9, "{n} ranks: |Δr| = {dr:e}, |Δv| = {dv:e}");
        }
    }
    let mut one = Simulation::from_state(read(), dpd.clone(), settings(1)).unwrap();
    one.run(50).unwrap();
    let (dr, dv) = common::largest_difference(&sys, &one.system.particles, &whole);
    eprintln!("resumed in one process: |Δr| ≤ {dr:.1e}, |Δv| ≤ {dv:.1e}");
    assert!(dr < 1e-9 && dv < 1e-9, "one process: |Δr| = {dr:e}, |Δv| = {dv:e}");
}

/// Under steady Lees–Edwards shear (γ̇ = 0.5, started on the streaming profile, with the rods):
/// z uncut (1x2x1: the local box carries the shear), z cut (1x1x2, 1x1x3, 1x2x2: the ghosts
/// across the sheared boundary carry it), all equal to one process within 1e-9 after 100 steps
/// (strain 0.5), with the shear stress; a grid that cuts x is refused.
#[test]
fn lees_edwards_shear_across_domains_matches_one_process() {
    let (mut sys, dpd, step) = settled_system(with_rods());
    common::start_on_profile(&mut sys, 0.5);
    let shear = biofilm_engine::simulation::Shear::Steady { rate: 0.5, start: step as f64 * 0.01 };
    let sheared = |threads| Settings { shear, ..settings(threads) };
    let mut one = Simulation::new_at(sys.clone(), dpd.clone(), sheared(1), step).unwrap();
    one.run(100).unwrap();
    let reference = one.thermo();
    for (n, grid) in [(2, "1x2x1"), (2, "1x1x2"), (3, "1x1x3"), (4, "1x2x2")] {
        let mut out = ThreadComm::run(n, |comm: &dyn Comm| {
            let mut d = Decomposed::new(comm, &sys, dpd.clone(), sheared(1), RankGrid::parse(grid).ok(), step).unwrap();
            d.run(100).unwrap();
            (d.gather(), d.thermo(), d.rebuilds())
        });
        let (p, th, rebuilds) = out.swap_remove(0);
        let (dr, dv) = common::sheared_difference(&one.system.bx, &p, &one.system.particles);
        let (pxz, want) = (th.pressure_tensor().0[4], reference.pressure_tensor().0[4]);
        eprintln!(
            "sheared, {grid}: |Δr| ≤ {dr:.1e}, |Δv| ≤ {dv:.1e}, P_xz {pxz:.6} against {want:.6}, {rebuilds} rebuilds"
        );
        assert!(dr < 1e-9 && dv < 1e-9, "{grid}: |Δr| = {dr:e}, |Δv| = {dv:e}");
        assert!((pxz - want).abs() < 1e-9 * want.abs().max(1.0), "{grid}: P_xz {pxz} against {want}");
    }
    let refused = ThreadComm::run(2, |comm: &dyn Comm| {
        Decomposed::new(comm, &sys, dpd.clone(), sheared(1), RankGrid::parse("2x1x1").ok(), step)
            .err()
            .unwrap()
            .to_string()
    });
    assert!(refused[0].contains("does not cut x"), "{}", refused[0]);
}

/// Bonds by their tags.
type TagPairs = Vec<(u32, u32)>;

/// The crosslink kinetics' view of a decomposed run: every 10 steps the eligible pairs within
/// 0.9 rc (between chain and rod beads, not bonded) are gathered from all ranks, a rule that
/// depends only on that list makes some bonds and breaks those 30 steps old, on every rank and
/// in the one-process run alike. The lists (tags exactly, distances within 1e-9) and the
/// trajectories (within 1e-9 after 100 steps) agree with one process on 3 ranks.
#[test]
fn bonds_made_and_broken_between_steps_as_in_one_process() {
    bonds_made_and_broken(1);
}

/// The same with 4 bond substeps (the substeps integrate the bonds made between steps).
#[test]
fn bonds_made_and_broken_between_steps_with_substeps_as_in_one_process() {
    bonds_made_and_broken(4);
}

fn bonds_made_and_broken(substeps: u32) {
    let s = Settings { bond_substeps: substeps, ..settings(1) };
    let (sys, dpd, step) = settled_system(with_rods());
    let kind: Vec<u16> =
        (0..sys.particles.len() as u32).map(|t| sys.particles.kind[sys.particles.index_of(t)]).collect();
    let eligible = |bonds: &biofilm_engine::Bonds, a: u32, b: u32| {
        kind[a as usize] == 1 && kind[b as usize] == 1 && a + 1 != b && !bonds.contains(a, b)
    };
    // The made bonds (with their window) and the bonds to break, from a candidate list.
    fn decide(window: u64, candidates: &[(u32, u32, f64)], made: &mut Vec<(u32, u32, u64)>) -> (TagPairs, TagPairs) {
        let broken: Vec<(u32, u32)> = made.iter().filter(|m| m.2 + 3 <= window).map(|m| (m.0, m.1)).collect();
        made.retain(|m| m.2 + 3 > window);
        let mut used = std::collections::HashSet::new();
        let mut new = Vec::new();
        for &(a, b, _) in candidates {
            if (a as u64 * 31 + b as u64 + window).is_multiple_of(7)
                && used.insert(a)
                && used.insert(b)
                && new.len() < 5
            {
                new.push((a, b));
                made.push((a, b, window));
            }
        }
        (new, broken)
    }
    let mut one = Simulation::new_at(sys.clone(), dpd.clone(), s.clone(), step).unwrap();
    let mut made = Vec::new();
    let mut lists = Vec::new();
    for window in 0..10 {
        let p = &one.system.particles;
        let mut cands: Vec<(u32, u32, f64)> = one
            .neighbour_list()
            .pairs()
            .filter_map(|(i, j)| {
                let (a, b) = (p.tag[i].min(p.tag[j]), p.tag[i].max(p.tag[j]));
                let d = one.system.bx.minimum_image(std::array::from_fn(|k| p.pos[i][k] - p.pos[j][k]));
                let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                (eligible(&one.system.bonds, a, b) && l < 0.9).then_some((a, b, l))
            })
            .collect();
        cands.sort_by_key(|&(a, b, _)| (a, b));
        let (new, broken) = decide(window, &cands, &mut made);
        for (a, b) in broken {
            one.system.bonds.remove(a, b).unwrap();
        }
        for (a, b) in new {
            one.system.bonds.add(a, b, 0).unwrap();
        }
        lists.push(cands);
        one.run(10).unwrap();
    }
    assert!(lists.iter().map(Vec::len).sum::<usize>() > 50, "the rule had candidates to choose from");
    let mut out = ThreadComm::run(3, |comm: &dyn Comm| {
        let mut d = Decomposed::new(comm, &sys, dpd.clone(), s.clone(), None, step).unwrap();
        let mut made = Vec::new();
        let mut seen = Vec::new();
        for window in 0..10 {
            let cands = d.pairs_within(0.9, |a, b| eligible(d.bonds(), a, b));
            let (new, broken) = decide(window, &cands, &mut made);
            for (a, b) in broken {
                d.bonds_mut().remove(a, b).unwrap();
            }
            for (a, b) in new {
                d.bonds_mut().add(a, b, 0).unwrap();
            }
            seen.push(cands);
            d.run(10).unwrap();
        }
        let pairs: Vec<(u32, u32)> = made.iter().map(|m| (m.0, m.1)).collect();
        (seen, d.gather(), d.bond_lengths(&pairs), pairs)
    });
    let (seen, p, lengths, pairs) = out.swap_remove(0);
    assert!(pairs.len() >= 5, "the rule made bonds: {pairs:?}");
    for (w, (a, b)) in seen.iter().zip(&lists).enumerate() {
        assert_eq!(
            a.iter().map(|c| (c.0, c.1)).collect::<Vec<_>>(),
            b.iter().map(|c| (c.0, c.1)).collect::<Vec<_>>(),
            "window {w}"
        );
        for (x, y) in a.iter().zip(b) {
            assert!((x.2 - y.2).abs() < 1e-9, "window {w}: {x:?} against {y:?}");
        }
    }
    let (dr, dv) = common::largest_difference(&sys, &p, &one.system.particles);
    eprintln!(
        "kinetics on 3 ranks: {} candidates over 10 windows, |Δr| ≤ {dr:.1e}, |Δv| ≤ {dv:.1e}",
        lists.iter().map(Vec::len).sum::<usize>()
    );
    assert!(dr < 1e-9 && dv < 1e-9, "|Δr| = {dr:e}, |Δv| = {dv:e}");
    let q = &one.system.particles;
    for ((a, b), l) in pairs.iter().zip(&lengths) {
        let d =
            one.system.bx.minimum_image(std::array::from_fn(|k| q.pos[q.index_of(*a)][k] - q.pos[q.index_of(*b)][k]));
        let want = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        assert!((l - want).abs() < 1e-9, "bond {a}-{b}: {l} against {want}");
    }
}

/// Over a long run the trajectories part (round-off grows at the Lyapunov rate), so the check
/// is statistical: the polymer solution of edge 10 on 3 ranks and in one process, 40 τ0 each
/// after 5 τ0, T and P sampled every 0.1 τ0, means within 4 standard errors (20 blocks).
#[test]
fn long_runs_have_the_one_process_temperature_and_pressure() {
    let (sys, dpd, step) = settled(FluidSpec::polymer(10.0, 13));
    let sample = |run: &mut dyn FnMut() -> (f64, f64)| {
        let (mut t, mut p) = (Vec::new(), Vec::new());
        for _ in 0..400 {
            let (a, b) = run();
            t.push(a);
            p.push(b);
        }
        (common::block_mean_err(&t, 20), common::block_mean_err(&p, 20))
    };
    let mut one = Simulation::new_at(sys.clone(), dpd.clone(), settings(1), step).unwrap();
    one.run(500).unwrap();
    let reference = sample(&mut || {
        one.run(10).unwrap();
        let th = one.thermo();
        (th.temperature, th.pressure())
    });
    let mut out = ThreadComm::run(3, |comm: &dyn Comm| {
        let mut d = Decomposed::new(comm, &sys, dpd.clone(), settings(1), None, step).unwrap();
        d.run(500).unwrap();
        sample(&mut || {
            d.run(10).unwrap();
            let th = d.thermo();
            (th.temperature, th.pressure())
        })
    });
    let decomposed = out.swap_remove(0);
    for (what, a, b) in [("T", decomposed.0, reference.0), ("P", decomposed.1, reference.1)] {
        let z = (a.0 - b.0) / (a.1 * a.1 + b.1 * b.1).sqrt();
        eprintln!("{what}: 3 ranks {:.5} ± {:.5}, one process {:.5} ± {:.5} (z = {z:.2})", a.0, a.1, b.0, b.1);
        assert!(z.abs() < 4.0, "{what}: {a:?} against {b:?}");
    }
}

/// The `in.polymer` setting, bonded pairs without their pair force (`special_bonds 0 1 1`):
/// the exclusions of bonds that cross domain faces hold on every rank, as in one process.
#[test]
fn bonded_pairs_excluded_as_in_one_process() {
    let (sys, dpd, step) = settled(FluidSpec::polymer(12.0, 17));
    let excluded = |threads| Settings { bonded_pairs_interact: false, ..settings(threads) };
    let mut one = Simulation::new_at(sys.clone(), dpd.clone(), excluded(1), step).unwrap();
    one.run(100).unwrap();
    let reference = one.thermo().pressure();
    for (n, grid) in [(3, "1x1x3"), (4, "2x2x1")] {
        let mut out = ThreadComm::run(n, |comm: &dyn Comm| {
            let mut d =
                Decomposed::new(comm, &sys, dpd.clone(), excluded(1), RankGrid::parse(grid).ok(), step).unwrap();
            d.run(100).unwrap();
            (d.gather(), d.thermo().pressure())
        });
        let (p, pressure) = out.swap_remove(0);
        let (dr, dv) = common::largest_difference(&sys, &p, &one.system.particles);
        assert!(dr < 1e-9 && dv < 1e-9, "{grid}: |Δr| = {dr:e}, |Δv| = {dv:e}");
        assert!((pressure / reference - 1.0).abs() < 1e-9, "{grid}: P {pressure} against {reference}");
    }
}

/// Whether coordinate `x` lies in the ghost layer of width `g` above (`upper`) or below the
/// interval [lo, hi) of a periodic axis of length `l`.
fn in_layer(x: f64, lo: f64, hi: f64, g: f64, l: f64, upper: bool) -> bool {
    let d = if upper { x - hi } else { lo - x };
    let d = d.rem_euclid(l);
    if upper { d < g } else { d > 0.0 && d <= g }
}

/// The ghosts are a half shell: each rank holds exactly the particles of other ranks within
/// the ghost width of its domain along the cut axes, on both sides of every cut axis but the
/// last, and only above it along the last (edges and corners included). On 1x1x2 that is one
/// layer per rank, half the full shell's count.
#[test]
fn ghosts_are_a_half_shell() {
    let (sys, dpd, step) = settled(FluidSpec::solvent(12.0, 3));
    let g = dpd.cutoff() + Settings::default().skin;
    let l = sys.bx.lengths();
    for grid in ["1x1x2", "1x2x2", "2x1x3"] {
        let rg = RankGrid::parse(grid).unwrap();
        let counts = ThreadComm::run(rg.ranks(), |comm: &dyn Comm| {
            let d = Decomposed::new(comm, &sys, dpd.clone(), settings(1), Some(rg), step).unwrap();
            (d.owned(), d.ghosts())
        });
        let half = rg.half_axis().unwrap();
        let mut all_ghosts = 0;
        for (rank, &(owned, ghosts)) in counts.iter().enumerate() {
            let c = rg.coords(rank);
            let edges = |k: usize| (rg.lower_edge(k, c[k], l[k]), rg.lower_edge(k, (c[k] + 1) % rg.dims[k], l[k]));
            let (mut mine, mut expected) = (0, 0);
            for r in &sys.particles.pos {
                let (mut inside, mut near) = (true, true);
                for k in (0..3).filter(|&k| rg.dims[k] > 1) {
                    let (lo, hi) = edges(k);
                    let hi = if hi <= lo { l[k] } else { hi };
                    let x = r[k].rem_euclid(l[k]);
                    let here = rg.owner_along(k, x, l[k]) == c[k];
                    inside &= here;
                    near &= here
                        || in_layer(x, lo, hi, g, l[k], true)
                        || (k != half && in_layer(x, lo, hi, g, l[k], false));
                }
                mine += usize::from(inside);
                expected += usize::from(near && !inside);
            }
            assert_eq!(owned, mine, "{grid}, rank {rank}: owned");
            assert_eq!(ghosts, expected, "{grid}, rank {rank}: ghosts");
            all_ghosts += ghosts;
        }
        eprintln!("{grid}: {all_ghosts} ghosts over {} ranks", rg.ranks());
    }
    // On 1x1x2 each rank holds one layer: g / L of the particles each, a quarter of them in all
    // within 5 %.
    let n = sys.particles.len() as f64;
    let two = ThreadComm::run(2, |comm: &dyn Comm| {
        Decomposed::new(comm, &sys, dpd.clone(), settings(1), RankGrid::parse("1x1x2").ok(), step).unwrap().ghosts()
    });
    let want = n * g / l[2];
    for got in two {
        assert!((got as f64 - want).abs() < 0.05 * want, "{got} ghosts against {want:.0} for one layer");
    }
}
