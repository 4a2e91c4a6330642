//! Lees–Edwards shear of the reference DPD fluid (ρ = 3, A = 25, γ = 4.5): the steady velocity
//! profile is linear with the imposed rate, momentum changes only by the boundary jumps, the
//! neighbour list never misses a pair while the images slide, and runs are bit-identical on
//! one and two threads.

use crate::common;

use biofilm_engine::simulation::Shear;
use biofilm_engine::thermo::total_momentum;
use biofilm_engine::{NO_BODY, Settings, Simulation};
use std::collections::HashSet;

/// Steady shear at γ̇ = 0.5 in a box of 8 (velocity jump 4 across the boundary): the mean x
/// velocity in 8 slices of z lies on γ̇ (z − L/2) within four standard errors in every slice,
/// and the fitted slope matches γ̇ within four of its standard errors.
///
/// Errors: each slice's mean over 20 blocks of 1000 steps (10 τ0, far longer than the
/// momentum relaxation time of one slice, (L/8)² ρ/η ≈ 3 τ0), so the blocks are nearly
/// independent; the standard error of a slice mean is about σ_v / √(192 · 20 · 10τ0 / τ_v)
/// ≈ 0.01, against a profile that spans ±2.
#[test]
fn steady_shear_profile_is_linear() {
    let (l, rate, bins) = (8.0, 0.5, 8usize);
    let mut sim = common::sheared_solvent(l, rate, 2, 3);
    sim.run(500).unwrap();
    let blocks = 20;
    let mut block_means = vec![Vec::new(); bins];
    for _ in 0..blocks {
        let (mut sum, mut count) = (vec![0.0; bins], vec![0.0; bins]);
        for _ in 0..100 {
            sim.run(10).unwrap();
            let bx = sim.system.bx;
            let p = &sim.system.particles;
            for i in 0..p.len() {
                // In the box's frame (a particle may have left it since the last rebuild).
                let (mut r, mut img, mut v) = (p.pos[i], [0; 3], p.vel[i]);
                bx.wrap(&mut r, &mut img, &mut v);
                let b = ((r[2] / l * bins as f64) as usize).min(bins - 1);
                sum[b] += v[0];
                count[b] += 1.0;
            }
        }
        for b in 0..bins {
            block_means[b].push(sum[b] / count[b]);
        }
    }
    let (mut sw, mut swx, mut swy, mut swxx, mut swxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (b, means) in block_means.iter().enumerate() {
        let (m, e) = common::block_mean_err(means, blocks);
        let z = (b as f64 + 0.5) * l / bins as f64;
        let expect = rate * (z - 0.5 * l);
        assert!((m - expect).abs() < 4.0 * e, "slice {b} at z = {z}: ⟨v_x⟩ = {m} ± {e}, profile {expect}");
        let w = 1.0 / (e * e);
        sw += w;
        swx += w * z;
        swy += w * m;
        swxx += w * z * z;
        swxy += w * z * m;
    }
    let det = sw * swxx - swx * swx;
    let slope = (sw * swxy - swx * swy) / det;
    let slope_err = (sw / det).sqrt();
    assert!((slope - rate).abs() < 4.0 * slope_err, "slope {slope} ± {slope_err}, imposed {rate}");
}

/// Pair forces conserve momentum; the only change is the jump −m u each time a particle leaves
/// through the top (and +m u through the bottom), so with u = γ̇ L fixed,
/// P_x + u Σ m n_z (n_z the image counts along z) stays at its start value, and P_y, P_z do not
/// move at all. Rigid bodies and bonds are present too (a body's momentum is that of its
/// unwrapped centre, which no jump touches). Bound: round-off, about 1e-16 per particle and
/// step accumulating as a random walk, times the velocity scale u = 4 of the jumps.
#[test]
fn momentum_changes_only_by_the_boundary_jumps() {
    let (mut sys, dpd) = common::mixed_system(8.0, 5);
    sys.thermalize(1.0, 5);
    let rate = 0.5;
    common::start_on_profile(&mut sys, rate);
    let shear = Shear::Steady { rate, start: 0.0 };
    let settings =
        Settings { dt: 0.01, threads: 2, seed: 5, bonded_pairs_interact: false, shear, ..Settings::default() };
    let mut sim = Simulation::new(sys, dpd, settings).unwrap();
    let conserved = |sim: &Simulation| {
        let mut p = total_momentum(&sim.system);
        let u = sim.system.bx.shear_velocity();
        let parts = &sim.system.particles;
        for i in 0..parts.len() {
            if parts.body[i] == NO_BODY {
                p[0] += u * sim.system.mass_of(i) * parts.image[i][2] as f64;
            }
        }
        p
    };
    let p0 = conserved(&sim);
    let n = sim.system.particles.len() as f64;
    let mut crossings = 0;
    for _ in 0..10 {
        sim.run(100).unwrap();
        let p = conserved(&sim);
        crossings = sim.system.particles.image.iter().map(|i| i[2].abs()).sum::<i32>();
        for k in 0..3 {
            let bound = 4.0 * 1e-16 * (n * 1000.0).sqrt() * 100.0;
            assert!((p[k] - p0[k]).abs() < bound, "momentum moved from {p0:?} to {p:?} (bound {bound:e})");
        }
    }
    assert!(crossings > 100, "the test needs many crossings of the sheared boundary ({crossings})");
    // Without the jump term the x momentum is not conserved: the test can fail.
    let raw = total_momentum(&sim.system);
    assert!((raw[0] - p0[0]).abs() > 1.0, "the jumps should have changed P_x: {raw:?} vs {p0:?}");
}

/// Shear switched on in a fluid at rest at a high rate (the offset moves 0.06 per step while
/// the particles have not picked up the flow yet, so the rebuilds come from the sliding images,
/// not from the particles' motion): every pair within the cutoff, found by brute force with the
/// sheared minimum image, is in the neighbour list at every step.
#[test]
fn neighbour_list_keeps_every_pair_while_images_slide() {
    let (sys, dpd) = biofilm_engine::setup::FluidSpec::solvent(6.0, 9).build().unwrap();
    let shear = Shear::Steady { rate: 5.0, start: 0.0 };
    let settings = Settings { dt: 0.002, threads: 2, seed: 9, shear, ..Settings::default() };
    let mut sim = Simulation::new(sys, dpd, settings).unwrap();
    let start_builds = sim.neighbour_list().rebuilds();
    for _ in 0..100 {
        sim.run(1).unwrap();
        assert_every_pair_listed(&sim);
    }
    // The shear is what forces the rebuilds here: the same fluid at rest rebuilds far less.
    let (sys, dpd) = biofilm_engine::setup::FluidSpec::solvent(6.0, 9).build().unwrap();
    let mut rest =
        Simulation::new(sys, dpd, Settings { dt: 0.002, threads: 2, seed: 9, ..Settings::default() }).unwrap();
    let rest_builds = rest.neighbour_list().rebuilds();
    rest.run(100).unwrap();
    let (sheared, unsheared) =
        (sim.neighbour_list().rebuilds() - start_builds, rest.neighbour_list().rebuilds() - rest_builds);
    assert!(sheared > 2 * unsheared, "the sliding images must force rebuilds: {sheared} vs {unsheared} at rest");
}

/// Every pair within the cutoff (1 rc), found by brute force with the box's sheared minimum
/// image, is in the neighbour list.
fn assert_every_pair_listed(sim: &Simulation) {
    let p = &sim.system.particles;
    let bx = sim.system.bx;
    let listed: HashSet<(usize, usize)> = sim.neighbour_list().pairs().map(|(i, j)| (i.min(j), i.max(j))).collect();
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let d = bx.minimum_image(std::array::from_fn(|k| p.pos[i][k] - p.pos[j][k]));
            if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < 1.0 {
                assert!(listed.contains(&(i, j)), "pair ({i}, {j}) at {d:?} missing at step {}", sim.step());
            }
        }
    }
}

fn sheared_everything(threads: usize, shear: Shear) -> Simulation {
    let (mut sys, dpd) = common::mixed_system(8.0, 11);
    sys.thermalize(1.0, 11);
    let settings = Settings { dt: 0.01, threads, seed: 11, bonded_pairs_interact: false, shear, ..Settings::default() };
    let mut sim = Simulation::new(sys, dpd, settings).unwrap();
    sim.run(150).unwrap();
    sim.system.bonds.add(0, 100, 0).unwrap();
    sim.system.bonds.remove(10, 11).unwrap();
    sim.run(150).unwrap();
    sim
}

/// Bonds, rigid bodies, bond changes, re-sorts and a strain offset that wraps past Lx: the same
/// bits on one and two threads, for steady and oscillatory shear.
#[test]
fn sheared_trajectory_is_the_same_on_one_and_two_threads() {
    for shear in
        [Shear::Steady { rate: 0.5, start: 0.0 }, Shear::Oscillatory { amplitude: 1.5, omega: 1.0, start: 0.5 }]
    {
        let (a, b) = (sheared_everything(1, shear), sheared_everything(2, shear));
        assert!(a.system.bx.is_sheared());
        assert_eq!(
            common::snapshot(&a),
            common::snapshot(&b),
            "trajectories differ between 1 and 2 threads under {shear:?}"
        );
        assert_eq!(a.thermo().pressure_tensor(), b.thermo().pressure_tensor());
    }
}

/// Positions, velocities and forces in storage order, as bits.
fn storage_bits(sim: &Simulation) -> Vec<[u64; 9]> {
    let p = &sim.system.particles;
    (0..p.len())
        .map(|i| {
            let (r, v, f) = (p.pos[i], p.vel[i], p.force[i]);
            [r[0], r[1], r[2], v[0], v[1], v[2], f[0], f[1], f[2]].map(f64::to_bits)
        })
        .collect()
}

/// A steady shear switched on live at γ = 0 changes no particle's position, velocity or force
/// and does not rebuild the list; the box then follows the new protocol (offset γ̇ (t − t0) Lz,
/// jump γ̇ Lz); an invalid protocol is refused, naming its field, and changes nothing.
#[test]
fn live_set_shear_changes_only_the_protocol() {
    let mut sim = common::everything(8.0, 2, 13);
    sim.run(60).unwrap();
    let (before, builds, t0) = (storage_bits(&sim), sim.neighbour_list().rebuilds(), sim.time());
    let shear = Shear::Steady { rate: 0.4, start: t0 };
    sim.set_shear(shear).unwrap();
    assert_eq!(storage_bits(&sim), before, "set_shear touched the particles");
    assert_eq!(sim.neighbour_list().rebuilds(), builds, "a switch at γ = 0 must not rebuild");
    assert_eq!(sim.shear(), shear);
    assert_eq!(sim.strain(), (0.0, 0.4));
    assert_eq!((sim.system.bx.shear_offset(), sim.system.bx.shear_velocity()), (0.0, 0.4 * 8.0));
    sim.run(25).unwrap();
    let (strain, rate) = sim.strain();
    assert_eq!((strain, rate), (0.4 * (sim.time() - t0), 0.4));
    assert!((sim.system.bx.shear_offset() - 0.4 * 0.25 * 8.0).abs() < 1e-12, "{:?}", sim.system.bx);
    assert_eq!(sim.system.bx.shear_velocity(), 0.4 * 8.0);
    for (bad, field) in [
        (Shear::Oscillatory { amplitude: 1.0, omega: 0.0, start: 0.0 }, "shear.omega"),
        (Shear::Steady { rate: f64::NAN, start: 0.0 }, "shear.rate"),
    ] {
        let e = sim.set_shear(bad).unwrap_err().to_string();
        assert!(e.contains(field), "{e}");
        assert_eq!(sim.shear(), shear);
    }
}

/// Steady shear switched on live in the reference fluid at rest (L = 6, γ̇ = 0.5): the flow
/// enters through the boundaries and after 15 τ0 the fitted slope of ⟨v_x⟩(z), averaged over
/// 15 τ0 more, is γ̇.
///
/// Tolerance: the deviation from the linear profile is periodic in z, and its part that the
/// fitted slope sees is rate Σ 6/(π² n²) exp(−n² t/τ) ≤ rate exp(−t/τ) with
/// τ = L² ρ/(4π² η) = 3.2 τ0 (η ≥ 0.85, see the viscosity tests), 0.005 after 15 τ0. The
/// thermal noise of one snapshot's slope is √(kBT/m / Σ (z − z̄)²) ≈ 0.023 for independent
/// velocities, a bound for the mean of correlated snapshots too; four of it are allowed.
#[test]
fn steady_shear_switched_on_live_develops_the_linear_profile() {
    let (l, rate) = (6.0, 0.5);
    let mut sim = common::solvent(l, 0.01, 2, 7);
    sim.run(200).unwrap();
    let t0 = sim.time();
    sim.set_shear(Shear::Steady { rate, start: t0 }).unwrap();
    sim.run(1500).unwrap();
    let (mut slopes, mut noise) = (Vec::new(), 0.0f64);
    for _ in 0..30 {
        sim.run(50).unwrap();
        let bx = sim.system.bx;
        let p = &sim.system.particles;
        let zv: Vec<(f64, f64)> = (0..p.len())
            .map(|i| {
                // In the box's frame (a particle may have left it since the last rebuild).
                let (mut r, mut img, mut v) = (p.pos[i], [0; 3], p.vel[i]);
                bx.wrap(&mut r, &mut img, &mut v);
                (r[2], v[0])
            })
            .collect();
        let n = zv.len() as f64;
        let (zm, vm) = (zv.iter().map(|x| x.0).sum::<f64>() / n, zv.iter().map(|x| x.1).sum::<f64>() / n);
        let szz: f64 = zv.iter().map(|x| (x.0 - zm).powi(2)).sum();
        let szv: f64 = zv.iter().map(|x| (x.0 - zm) * (x.1 - vm)).sum();
        slopes.push(szv / szz);
        noise = noise.max((sim.thermo().temperature / szz).sqrt());
    }
    let slope = slopes.iter().sum::<f64>() / slopes.len() as f64;
    let transient = rate * (-15.0 / (l * l * 3.0 / (4.0 * std::f64::consts::PI.powi(2) * 0.85))).exp();
    let tol = transient + 4.0 * noise;
    eprintln!("live steady shear: slope {slope:.4}, imposed {rate}, tolerance {tol:.4} (noise {noise:.4})");
    assert!((slope - rate).abs() < tol, "slope {slope} of ⟨v_x⟩(z), imposed {rate} (tolerance {tol})");
}

/// Switching live to a protocol that is already strained (an oscillation started in the past),
/// and later off again at a non-zero strain, jumps the offset; the list is rebuilt at once for
/// the new offset (every particle wrapped into the box, counted as one rebuild) and keeps every
/// pair within the cutoff, at the switch and at every step after it.
#[test]
fn live_switch_to_a_strained_protocol_keeps_the_neighbour_list_complete() {
    let l = 6.0;
    let mut sim = common::solvent(l, 0.01, 2, 17);
    sim.run(100).unwrap();
    let shear = Shear::Oscillatory { amplitude: 0.7, omega: 1.3, start: 0.0 };
    for (next, expect_offset) in [(shear, 0.7 * (1.3f64).sin() * l), (Shear::None, 0.0)] {
        let builds = sim.neighbour_list().rebuilds();
        sim.set_shear(next).unwrap();
        assert_eq!(sim.neighbour_list().rebuilds(), builds + 1, "a jump of the strain must rebuild the list");
        assert!((sim.system.bx.shear_offset() - expect_offset).abs() < 1e-12, "{:?}", sim.system.bx);
        for r in &sim.system.particles.pos {
            assert!((0..3).all(|k| r[k] >= 0.0 && r[k] < l), "{r:?} not wrapped");
        }
        assert_every_pair_listed(&sim);
        for _ in 0..50 {
            sim.run(1).unwrap();
            assert_every_pair_listed(&sim);
        }
        assert_eq!(sim.system.bx.is_sheared(), next != Shear::None);
    }
}
