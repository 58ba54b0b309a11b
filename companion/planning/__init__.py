"""The paper (Hota & Ghose 2017): the vehicle, transitions, loops, the combined selection,
obstacles and fences (Sec. 4), densification."""
