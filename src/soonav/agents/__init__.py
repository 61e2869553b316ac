"""soonav.agents."""
