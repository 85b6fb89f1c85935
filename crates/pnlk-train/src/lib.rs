//! PointNet and the differentiable LK loop in burn, for training; bound to pnlk's fused
//! inference path by parity tests.
