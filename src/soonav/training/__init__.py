"""soonav.training."""
