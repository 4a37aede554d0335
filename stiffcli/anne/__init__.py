"""Training ANNE's network bank from labelled runs (thesis sec. 5.3.3)."""

from stiffcli.anne.train import TrainOptions, TrainReport, build_datasets, train_anne, train_bank

__all__ = ["TrainOptions", "TrainReport", "build_datasets", "train_anne", "train_bank"]
