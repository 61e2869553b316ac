"""soonav.env."""
