"""Core types every layer shares: errors, file checks, the batch contract, the Forecast,
Gaussians, batch blocking, mirroring."""
