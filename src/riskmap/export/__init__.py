"""Costmaps out: grid_map_msgs/GridMap messages (``gridmap``) and the ``riskmap costmap`` pipeline
(``costmap``). ``gridmap``'s array conversions need only NumPy; writing bags needs rosbags."""
