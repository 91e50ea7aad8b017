"""Study policy tables as agents (placeholder until written)."""
