// Point light terms of thesis section 5.4.2.

// 1 / (c + l*d + q*d*d); with SAFE_MATH the denominator never drops below c.
float attenuation(float d) {
    float denom = ATT_C + ATT_L * d + ATT_Q * d * d;
#if SAFE_MATH
    denom = max(denom, ATT_C);
#endif
    return 1.0 / denom;
}

#if FEAT_SPECULAR
// Blinn-Phong as the thesis: 0.5 * pow(max(dot(N, H), 0), shininess) * att, only where lit.
float specular_power(vec3 n, vec3 L, vec3 V, float att) {
    vec3 H = safe_normalize(L + V, n);
    return 0.5 * pow(max(dot(n, H), 0.0), SHININESS) * att;
}
#endif
