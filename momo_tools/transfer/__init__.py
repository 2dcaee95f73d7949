"""MoMo motion transfer: the batch of leaders, followers and outputs, the mixing window, the sampling loop."""
