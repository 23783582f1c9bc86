"""link_firmware"""
