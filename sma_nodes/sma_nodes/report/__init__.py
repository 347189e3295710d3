"""Human-facing output of a campaign: the results table (figures come later)."""
