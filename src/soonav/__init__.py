"""soonav: Scenario Oriented Object Navigation (SOON) without a simulator build."""

__version__ = "0.1.0"
