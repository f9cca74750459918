"""Post-processing of the fields after the collision (stage 5: velocity, damage -> **fragments**)."""
