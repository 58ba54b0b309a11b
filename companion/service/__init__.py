"""The onboard daemon (`companion serve`)."""
