"""Adapt a sim-to-real DQN to real faces from unlabeled frames: AdaBN on the real persons 1-10.

A drone team can always film faces without pose labels. This re-estimates the agent's batch norm statistics on
the real HPID crops of the development persons 1-10 (every pose of both series, read as images only: no label
is used), keeps every weight, and writes the adapted agent. Score it on the exam persons 11-15 once:

    python training/adapt_bn.py --agent models/sim2real-dqn.safetensors --hpid ../shared/hpid \\
        --out models/sim2real-dqn-adabn.safetensors
    mjfrontal evaluate --agent models/sim2real-dqn-adabn.safetensors --hpid ../shared/hpid --backend lookup \\
        --every-start --split test
"""
import argparse
import sys

import numpy as np

from mjfrontal.agents import make_agent
from mjfrontal.agents.adapt import adapt_batch_norm
from mjfrontal.agents.ensemble import save_q_network
from mjfrontal.agents.policies import QNetworkAgent
from mjfrontal.agents.qnet import rgb01_preprocess
from mjfrontal.data import load_hpid

PERSONS = range(1, 11)  # the development persons: the frames a team filmed without labels


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agent", required=True, help="a DQN we trained, or an ensemble of them (safetensors)")
    parser.add_argument("--hpid", required=True, help="the real HPID; only persons 1-10's images are read")
    parser.add_argument("--out", required=True, help="the adapted agent (safetensors)")
    parser.add_argument("--cache-dir", default=None)
    args = parser.parse_args(argv)
    agent = make_agent(args.agent)
    if not isinstance(agent, QNetworkAgent) or agent.preprocess is not rgb01_preprocess:
        parser.error(f"--agent {args.agent}: expected a DQN we trained or an ensemble of them")
    real = load_hpid(args.hpid, cache_dir=args.cache_dir)
    series = [s for s in range(real.n_series) if s // 2 + 1 in PERSONS]
    images = np.asarray(real.crops[series]).reshape(-1, 64, 64, 3)  # every pose; the labels are never read
    adapted = adapt_batch_norm(agent.net, images, rgb01_preprocess)  # an ensemble: each member's statistics
    note = {"adapted_from": args.agent, "adapted_on": f"unlabeled real HPID crops of persons {PERSONS.start}-"
            f"{PERSONS.stop - 1} ({len(images)} images), AdaBN"}
    save_q_network(adapted, args.out, **note)  # an ensemble flown mirrored stays so
    print(f"wrote {args.out}: batch norm statistics of {len(images)} unlabeled crops", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
