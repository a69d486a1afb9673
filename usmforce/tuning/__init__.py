"""Equal-effort gain tuning of the controller laws (robust and nominal objectives)."""
