"""The world the ego drives in: scenario files, the road map and Frenet frames, traffic (IDM
drivers and hidden agents), and plane geometry. Nothing here knows about sensors or planners."""
