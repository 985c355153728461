"""The node runtime: cycle clock, one realtime loop and one lockstep master/follower pair for both nodes."""
