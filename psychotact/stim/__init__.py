"""The stimulator: device profile, text protocol, links, driver, safety, simulator.

Start with :func:`psychotact.stim.driver.open_stimulator`.
"""
