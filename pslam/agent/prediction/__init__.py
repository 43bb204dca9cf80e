"""Structure prediction (Chang et al., IEEE T-RO 2007): frontiers, features, registration Γ,
Dice similarity Ψ, hypotheses, the S2 structure likelihood and the predictor."""
