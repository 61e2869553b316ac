"""soonav.features."""
