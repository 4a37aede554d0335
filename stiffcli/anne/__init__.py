"""Training ANNE's network bank from labelled runs (thesis sec. 5.3.3)."""

from stiffcli.anne.train import TrainingRun, TrainOptions, TrainReport, build_datasets, train_bank

__all__ = ["TrainOptions", "TrainReport", "TrainingRun", "build_datasets", "train_bank"]
