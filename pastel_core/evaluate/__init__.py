"""Stage 7, evaluation: DyCheck-protocol metrics and their peers (docs/evaluation.md)."""
