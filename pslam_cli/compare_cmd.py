"""``pslam compare explorers``: plain vs prediction-aware frontier exploration over worlds and seeds.

Each episode runs in the exploration environment with the P-SLAM agent inside (30 particles by
default) and no termination at the coverage goal, until the explorer has no frontier left or the
step limit. Metrics per episode (:meth:`pslam_agent.episodes.EpisodeResult.metrics`): travel (true
path length, m) and steps to 85 % / 90 % of the reachable floor covered by the combined map
(observed ∪ predicted) and by the observed map alone, final coverage, ATE, hit rates. The table
gives mean ± std over episodes and the travel saving of the prediction-aware explorer.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def register(sub) -> None:
    p = sub.add_parser("compare", help="experiments that compare agents (explorers)",
                       description=__doc__.split("\n\n")[0])
    what = p.add_subparsers(dest="what", metavar="WHAT")
    what.required = True
    e = what.add_parser("explorers", help="plain vs prediction-aware frontier exploration",
                        description=__doc__.split("\n\n")[1])
    e.add_argument("--worlds", nargs="+", default=["office", "random"],
                   help="world names; 'random' means generated offices, one per seed (default: office random)")
    e.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="episode seeds (default: 0 1 2)")
    e.add_argument("--particles", type=int, default=30)
    e.add_argument("--max-steps", type=int, default=4000)
    e.add_argument("--psi-trust", type=float, default=0.8,
                   help="active hypotheses with Ψ at least this are trusted by the prediction-aware explorer")
    e.add_argument("--out", default="out/compare-explorers", help="folder for results.json and table.md")
    e.set_defaults(handler=run_compare_explorers)


def _fmt(stat: dict, digits: int = 1) -> str:
    if stat["mean"] is None:
        return "n/a"
    s = f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f}"
    return s + (f" ({stat['missing']} never)" if stat["missing"] else "")


def run_compare_explorers(args) -> int:
    import gymnasium as gym

    import pslam_env  # noqa: F401
    from pslam_agent.episodes import run_exploration, summarize
    from pslam_cli.main import CommandError

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    rows = []
    for world in args.worlds:
        env_id = "PSlam/RandomOffice-Explore-v0" if world == "random" else "PSlam/Office-Explore-v0"
        kwargs = {} if world == "random" else {"world": world}
        per = {}
        for explorer in ("frontier", "prediction-aware"):
            eps = []
            for seed in args.seeds:
                try:
                    env = gym.make(env_id, config={"particles": args.particles, "coverage_goal": 1.0},
                                   max_episode_steps=args.max_steps, **kwargs)
                except FileNotFoundError as e:
                    raise CommandError(str(e)) from None
                eps.append(run_exploration(env, explorer, seed=seed, psi_trust=args.psi_trust, progress=True))
                env.close()
            per[explorer] = eps
        results[world] = {k: [r.metrics() for r in v] for k, v in per.items()}
        travel_keys = [f"travel_to_{lv}_{kind}_m" for lv in ("85", "90") for kind in ("combined", "observed")]
        keys = travel_keys + ["final_coverage", "ate_m", "cell_hit_rate", "hypothesis_hit_rate"]
        s = {k: summarize(v, keys) for k, v in per.items()}
        for level in ("85", "90"):
            for kind in ("combined", "observed"):
                key = f"travel_to_{level}_{kind}_m"
                f, p = s["frontier"][key], s["prediction-aware"][key]
                saving = None
                if f["mean"] and p["mean"] is not None:
                    saving = 1.0 - p["mean"] / f["mean"]
                rows.append((world, f"travel to {level} % ({kind})", _fmt(f), _fmt(p),
                             "n/a" if saving is None else f"{saving:+.1%}"))
        for key, label, d in (("final_coverage", "final coverage (combined)", 3), ("ate_m", "ATE (m)", 3),
                              ("cell_hit_rate", "cell hit rate", 3), ("hypothesis_hit_rate", "hypothesis hit rate", 3)):
            rows.append((world, label, _fmt(s["frontier"][key], d), _fmt(s["prediction-aware"][key], d), ""))
    md = ["| world | metric | frontier | prediction-aware | saving |", "|---|---|---|---|---|"]
    md += [f"| {' | '.join(r)} |" for r in rows]
    header = (f"`pslam compare explorers --worlds {' '.join(args.worlds)} --seeds {' '.join(map(str, args.seeds))} "
              f"--particles {args.particles}` (mean ± std over seeds; saving = 1 − aware / plain)")
    (out / "table.md").write_text(header + "\n\n" + "\n".join(md) + "\n")
    (out / "results.json").write_text(json.dumps(results, indent=1))
    print(header)
    print("\n".join(md))
    print(f"\nwrote {out / 'table.md'}, {out / 'results.json'}")
    return 0
