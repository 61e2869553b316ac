"""soonav.synth."""
