"""host_planner"""
