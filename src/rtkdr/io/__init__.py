"""Reading and writing: drive folders, raw device logs, the plane, fused tracks."""
