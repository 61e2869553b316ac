"""soonav.experiments."""
