"""soonav.viz."""
