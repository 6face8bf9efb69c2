# Something that blocks the ego's view: a building, or another vehicle's footprint.
# Units: polygon vertices [m] in the map frame, counter-clockwise, not closed (the last vertex
# does not repeat the first), z = 0. geometry_msgs/Polygon would be float32; these are float64.

uint8 STATIC_BUILDING=0
uint8 DYNAMIC_VEHICLE=1

# For DYNAMIC_VEHICLE, the id of the agent whose footprint this is.
uint32 id
uint8 kind
geometry_msgs/Point[] polygon
