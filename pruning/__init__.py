"""rosebot.pruning: rules that turn a reconstructed plant into cuts (pure: dataclasses in, cuts out)."""

__all__: list[str] = []
