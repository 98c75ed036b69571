"""Scoring: the torchmetrics metrics and the ApolloScape challenge's own scorer."""
