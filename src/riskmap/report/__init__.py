"""Figures and reports (the only place riskmap imports matplotlib)."""
