"""soonav.evaluation."""
