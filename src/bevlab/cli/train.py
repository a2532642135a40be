"""Train a BEV network: ``bevlab-train [+experiment=...] [overrides]`` (or
``python src/train.py ...``, ``python -m bevlab.cli.train ...``).

Writes ``config.yaml``, ``metrics.json`` and ``checkpoints/`` into a stable run directory
named by the run key of the resolved config (``bevlab.config.config_hash``); rerunning the
same command resumes from ``checkpoints/last.ckpt``.
"""

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from lightning.pytorch.utilities import rank_zero_only
from omegaconf import DictConfig, OmegaConf

from bevlab.cli import user_errors_in_one_line
from bevlab.config import check_same_run, register_resolvers

register_resolvers()


@hydra.main(version_base="1.3", config_path="../conf", config_name="train")
@user_errors_in_one_line("train")
def main(cfg: DictConfig) -> None:
    from bevlab.jobs import train

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    check_same_run(cfg, run_dir / "config.yaml")
    if rank_zero_only.rank == 0:  # the other ranks of a DDP launch run the same command
        OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
    train(cfg, run_dir)


if __name__ == "__main__":
    main()
