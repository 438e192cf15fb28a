"""Bad input and faults: every case run through the CLI as a user would (issue 7)."""
