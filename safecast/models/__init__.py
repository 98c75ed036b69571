"""The networks: SafeCast and SafeCast-small, CS-LSTM, constant velocity, the registry by
name."""
