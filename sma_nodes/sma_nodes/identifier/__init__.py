"""What the identifier needs beyond the core: trial assembly from messages, the trial lifecycle,
bag recording, the per-trial result store, and the offline re-identification of bags."""
