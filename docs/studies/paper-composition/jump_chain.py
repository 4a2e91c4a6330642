#!/usr/bin/env python3
"""How far the paper scheme's jump-chain weighting moves the crosslink counts (issue 14, item 4).

The paper scheme executes one event per window, event k chosen with probability λ_k / D(s),
D(s) = Σ_k λ_k the total propensity of state s (creations λc = exp(−E_a) of every free eligible
pair, breakages λb = exp(−(E_a − U_bs(l))) of every crosslink, U_bs = K (l − l_CL)² − E_e;
energies in kBT, lengths in rc). With the geometry held, the stationary law of that chain is
π_J(s) ∝ π(s) D(s), the time-weighted law π times the total propensity (MODEL.md; the unit test
`paper_scheme_samples_its_jump_chain` in crates/model/src/kinetics.rs). Adding one crosslink to a
state therefore multiplies its weight by ρ = D(s) / D(s − that crosslink) on top of the Boltzmann
factor: ln ρ acts as an extra binding energy of that bond, and by the fluctuation–response
identity of §4.4 it moves ln⟨N⟩ of its channel by about F · ⟨ln ρ⟩ (F the channel's Fano
factor).

For every trajectory frame of the production (t > the run's equilibration) of each run given,
this script rebuilds the candidates and crosslinks from the GSD frame (positions, bond groups,
types; chains from the backbone bonds) and measures, in units of λc: the free eligible pairs C
per channel, the breakage total B, and ln ρ of every crosslink (breaking it removes its λb and
makes active every candidate of its two linkers whose other end is free). It prints, in markdown,
per run: frames, mean C and B, N_pp and N_pb, and ⟨ln ρ⟩ per channel (mean over the frames of
each frame's mean, ± the error of their scatter).

Needs numpy and the gsd package (`pip install gsd`), and windows.py beside it. Usage:
    python3 jump_chain.py RUN_DIR [RUN_DIR ...]
"""
import math
import sys
import tomllib

import gsd.hoomd
import numpy as np

import studyio
from windows import mean_err


def minimum_image(d, box):
    return d - box * np.round(d / box)


def chains(polymer, backbone):
    """Chain label of each polymer bead: connected components of the backbone bonds."""
    parent = {int(p): int(p) for p in polymer}

    def root(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in backbone:
        parent[root(int(a))] = root(int(b))
    return np.array([root(int(p)) for p in polymer])


def frame_stats(frame, cl):
    """C (free eligible pairs per channel), B (breakage total) and ln ρ of each crosslink per
    channel, in units of λc, for one frame."""
    box = float(frame.configuration.box[0])
    x = frame.particles.position.astype(float)
    types = list(frame.particles.types)
    bond_types = list(frame.bonds.types)
    polymer = np.where(frame.particles.typeid == types.index("P"))[0]
    sticky = np.where(frame.particles.typeid == types.index("BS"))[0]
    group, typeid = frame.bonds.group, frame.bonds.typeid
    chain = chains(polymer, group[typeid == bond_types.index("backbone")])
    channel_of = {bond_types.index("crosslink_pp"): "pp", bond_types.index("crosslink_pb"): "pb"}

    partner, links = {}, []
    for (a, b), t in zip(group, typeid):
        if t in channel_of:
            a, b = int(a), int(b)
            partner[a], partner[b] = b, a
            links.append((a, b, channel_of[t], float(np.linalg.norm(minimum_image(x[a] - x[b], box)))))

    def pairs(first, second, keep):
        d = np.linalg.norm(minimum_image(x[first][:, None] - x[second][None], box), axis=2)
        i, j = np.where((d >= cl["r_min"]) & (d <= cl["r_max"]) & keep)
        return [(int(first[a]), int(second[b])) for a, b in zip(i, j)]

    n = len(polymer)
    upper = np.arange(n)[:, None] < np.arange(n)[None]
    candidates = {
        "pp": pairs(polymer, polymer, upper & (chain[:, None] != chain[None])),
        "pb": pairs(polymer, sticky, np.ones((n, len(sticky)), bool)),
    }
    by_linker = {}
    for c in candidates["pp"] + candidates["pb"]:
        for end in c:
            by_linker.setdefault(end, []).append(c)

    def free(a):
        return a not in partner

    def breakage(c, length):
        energy = cl["e_pp"] if c == "pp" else cl["e_pb"]
        return math.exp(cl["k"] * (length - cl["l0"]) ** 2 - energy)

    free_pairs = {c: sum(free(a) and free(b) for a, b in candidates[c]) for c in candidates}
    total = sum(free_pairs.values()) + sum(breakage(c, length) for _, _, c, length in links)
    log_rho = {"pp": [], "pb": []}
    for a, b, c, length in links:
        restored = {p for end in (a, b) for p in by_linker.get(end, []) if all(q in (a, b) or free(q) for q in p)}
        log_rho[c].append(math.log(total / (total - breakage(c, length) + len(restored))))
    counts = {c: len(log_rho[c]) for c in log_rho}
    return free_pairs, total - sum(free_pairs.values()), counts, log_rho


def fmt(m, e, digits):
    if m is None:
        return "–"
    return f"{m:+.{digits}f}" + (f" ± {e:.{digits}f}" if e is not None else "")


def main():
    print("| run | scheme, E_e,pp, E_e,pb, r | frames | C_pp | C_pb | B | N_pp | N_pb | ⟨ln ρ⟩ p–p | ⟨ln ρ⟩ p–b |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for run in sys.argv[1:]:
        cfg = tomllib.load(open(f"{run}/config.toml", "rb"))
        cl, dt = cfg["crosslinks"], cfg["run"]["dt"]
        rows = [
            frame_stats(f, cl)
            for f in gsd.hoomd.open(f"{run}/trajectory.gsd")
            if f.configuration.step * dt > cfg["run"]["equilibration"]
        ]
        if not rows:
            print(f"| {run} | no production frame |  |  |  |  |  |  |  |  |")
            continue
        avg = lambda f: sum(f(r) for r in rows) / len(rows)
        frame_means = {c: [sum(r[3][c]) / len(r[3][c]) for r in rows if r[3][c]] for c in ("pp", "pb")}
        rho = {c: mean_err(v) if v else (None, None) for c, v in frame_means.items()}
        what = f"{cl['scheme']}, {cl['e_pp']:g}, {cl['e_pb']:g}, {cfg['bacteria']['sticky_fraction']:g}"
        print(f"| {run} | {what} | {len(rows)} | {avg(lambda r: r[0]['pp']):.0f} | {avg(lambda r: r[0]['pb']):.0f} "
              f"| {avg(lambda r: r[1]):.0f} | {avg(lambda r: r[2]['pp']):.0f} | {avg(lambda r: r[2]['pb']):.1f} "
              f"| {fmt(*rho['pp'], 3)} | {fmt(*rho['pb'], 3)} |")


if __name__ == "__main__":
    studyio.run(main)
