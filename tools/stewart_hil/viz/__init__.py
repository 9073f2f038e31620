"""The rig in Foxglove: the scene's geometry (scene), the LCM traffic as Foxglove topics (view),
the live WebSocket server (live); `stewart-hil export --mcap` writes the same topics to a file."""
