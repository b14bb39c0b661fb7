"""The simulated robot at work: tracking plans in MuJoCo, severing branches, the obstacles control avoids."""
