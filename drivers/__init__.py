"""The walker board's CAN interface (DBC, codec, BoardClient) and the virtual robot; knows
nothing of protocols, MCAP or Rerun."""
