"""The networks: SafeCast and SafeCast-small, CS-LSTM, constant velocity. A LightningModule is
given one (``model.net: {class_path: …, init_args: {config: …}}``); each takes its settings as
one ``config`` dataclass whose ``t_f`` and ``dt`` are the data's time base."""
