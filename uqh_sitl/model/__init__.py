"""The vehicle model: the rigid-body plant of Eq. 1-3 with its ground (plant), the vehicle's
constants and mixer (vehicle, vehicles/*.yaml), the battery pack (battery)."""
