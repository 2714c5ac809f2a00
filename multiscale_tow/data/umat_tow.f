C ======================================================================
C  umat_tow.f -- Abaqus/Standard UMAT for a multiscale_tow
C  transverse-compression law (shipped with the Python package
C  multiscale_tow; the constants are written by
C  "multiscale-tow export LAW.json --format abaqus", material
C  <NAME>_UMAT, *USER MATERIAL, CONSTANTS=n).
C
C  Constitutive choice (documented in docs/exports.md):
C  * Material direction 2 is the tow's thickness direction (the micro
C    model's plate direction). The law is the uniaxial-strain law of
C    the micro model: with the compressive strain
C        EPS = -(STRAN(2) + DSTRAN(2))
C    the stress is STRESS(2) = -p(EPS) and the consistent tangent
C    DDSDDE(2,2) = dp/dEPS (the law is elastic: the stress is a
C    function of the total strain, so this is exact).
C  * In tension (EPS <= 0) a dry tow carries no transverse stress:
C    STRESS(2) = 0; DDSDDE(2,2) = the law's slope at EPS = 0+ where it
C    is finite and positive (exponential A B, toll kE Vf0**n n,
C    spline: its first knot slope), else 1E-3 * EL (power): the
C    stiffness the first compressive iteration needs.
C  * Beyond EPS = 0.95 (far outside any fitted range; the toll law is
C    singular at EPS = 1) the UMAT asks Abaqus to cut the increment
C    back (PNEWDT = 0.25) and evaluates the law at EPS = 0.95.
C  * The other direct components I /= 2 are linear elastic and
C    uncoupled: STRESS(I) = EL * E(I), DDSDDE(I,I) = EL.
C  * Every shear component (engineering shear strain) is linear:
C    STRESS(I) = G * E(I), DDSDDE(I,I) = G.
C    EL and G are stated assumptions (the meso model's C11/C22 and
C    C66/C22 times the secant modulus), not measured by compression.
C  * Small-strain kinematics: EPS is the nominal strain of the law.
C    Under NLGEOM Abaqus passes logarithmic strains; for the law's
C    range (a few per cent) the difference is below EPS/2 relative.
C  * STATEV(1) (if NSTATV >= 1) = EPS. SSE, SPD, SCD are not set.
C
C  Constants (PROPS), in the export's unit system:
C    PROPS(1)  model code: 1 power, 2 exponential, 3 toll, 4 spline
C    PROPS(2)  EL   modulus of the other direct components
C    PROPS(3)  G    shear modulus
C    power       (NPROPS = 5): PROPS(4) = A, PROPS(5) = n
C                p = A EPS**n,  dp = A n EPS**(n-1)
C    exponential (NPROPS = 5): PROPS(4) = A, PROPS(5) = B
C                p = A (exp(B EPS) - 1),  dp = A B exp(B EPS)
C    toll        (NPROPS = 6): PROPS(4) = kE, PROPS(5) = n,
C                PROPS(6) = Vf0 (initial fibre volume fraction)
C                p = kE Vf0**n ((1 - EPS)**(-n) - 1)
C                dp = kE Vf0**n n (1 - EPS)**(-n-1)
C    spline      (NPROPS = 4 + 3 K): PROPS(4) = K (number of knots),
C                PROPS(5 .. 4+K)      knots T(1) = 0 < T(2) < ...,
C                PROPS(5+K .. 4+2K)   p at the knots,
C                PROPS(5+2K .. 4+3K)  dp/dEPS at the knots;
C                cubic Hermite interpolation between the knots (the
C                law's monotone PCHIP), the last cubic continued
C                beyond the last knot.
C ======================================================================
      SUBROUTINE UMAT(STRESS,STATEV,DDSDDE,SSE,SPD,SCD,
     1 RPL,DDSDDT,DRPLDE,DRPLDT,
     2 STRAN,DSTRAN,TIME,DTIME,TEMP,DTEMP,PREDEF,DPRED,CMNAME,
     3 NDI,NSHR,NTENS,NSTATV,PROPS,NPROPS,COORDS,DROT,PNEWDT,
     4 CELENT,DFGRD0,DFGRD1,NOEL,NPT,LAYER,KSPT,JSTEP,KINC)
C
      INCLUDE 'ABA_PARAM.INC'
C
      CHARACTER*80 CMNAME
      DIMENSION STRESS(NTENS),STATEV(NSTATV),
     1 DDSDDE(NTENS,NTENS),DDSDDT(NTENS),DRPLDE(NTENS),
     2 STRAN(NTENS),DSTRAN(NTENS),TIME(2),PREDEF(1),DPRED(1),
     3 PROPS(NPROPS),COORDS(3),DROT(3,3),DFGRD0(3,3),DFGRD1(3,3),
     4 JSTEP(4)
C
      IF (NDI .LT. 2) THEN
         WRITE(*,*) 'UMAT_TOW: needs direction 2 (NDI >= 2), got ',
     1        NDI
         CALL XIT
      END IF
      CALL TOWCHK(PROPS, NPROPS)
      EL = PROPS(2)
      G = PROPS(3)
      DO I = 1, NTENS
         DO J = 1, NTENS
            DDSDDE(I, J) = 0.0D0
         END DO
      END DO
      DO I = 1, NTENS
         E = STRAN(I) + DSTRAN(I)
         IF (I .EQ. 2) THEN
            EPS = -E
            IF (EPS .GT. 0.95D0) THEN
               PNEWDT = MIN(PNEWDT, 0.25D0)
               EPS = 0.95D0
            END IF
            IF (EPS .GT. 0.0D0) THEN
               CALL TOWLAW(PROPS, NPROPS, EPS, P, DP)
               STRESS(2) = -P
               DDSDDE(2, 2) = DP
            ELSE
               STRESS(2) = 0.0D0
               DDSDDE(2, 2) = 1.0D-3 * EL
               CALL TOWDP0(PROPS, NPROPS, DP0)
               IF (DP0 .GT. 0.0D0 .AND. DP0 .LT. 1.0D300)
     1            DDSDDE(2, 2) = DP0
            END IF
            IF (NSTATV .GE. 1) STATEV(1) = EPS
         ELSE IF (I .LE. NDI) THEN
            STRESS(I) = EL * E
            DDSDDE(I, I) = EL
         ELSE
            STRESS(I) = G * E
            DDSDDE(I, I) = G
         END IF
      END DO
      RETURN
      END
C
C ----------------------------------------------------------------------
C  TOWCHK: the constants are a law this UMAT knows, with the right count
C ----------------------------------------------------------------------
      SUBROUTINE TOWCHK(PROPS, NPROPS)
      INCLUDE 'ABA_PARAM.INC'
      DIMENSION PROPS(NPROPS)
      NEED = -1
      IF (NPROPS .GE. 4) THEN
         MODEL = NINT(PROPS(1))
         IF (MODEL .EQ. 1 .OR. MODEL .EQ. 2) NEED = 5
         IF (MODEL .EQ. 3) NEED = 6
         IF (MODEL .EQ. 4) NEED = 4 + 3 * NINT(PROPS(4))
      END IF
      IF (NEED .NE. NPROPS) THEN
         WRITE(*,*) 'UMAT_TOW: constants do not match a law:',
     1        ' NPROPS = ', NPROPS, ', model code ', PROPS(1)
         CALL XIT
      END IF
      RETURN
      END
C
C ----------------------------------------------------------------------
C  TOWDP0: the law's slope at EPS = 0+ (0 where not finite: power)
C ----------------------------------------------------------------------
      SUBROUTINE TOWDP0(PROPS, NPROPS, DP0)
      INCLUDE 'ABA_PARAM.INC'
      DIMENSION PROPS(NPROPS)
      MODEL = NINT(PROPS(1))
      DP0 = 0.0D0
      IF (MODEL .EQ. 2) DP0 = PROPS(4) * PROPS(5)
      IF (MODEL .EQ. 3) DP0 = PROPS(4) * PROPS(6)**PROPS(5) * PROPS(5)
      IF (MODEL .EQ. 4) DP0 = PROPS(5 + 2 * NINT(PROPS(4)))
      RETURN
      END
C
C ----------------------------------------------------------------------
C  TOWLAW: pressure P and tangent DP = dP/dEPS at compressive strain EPS
C ----------------------------------------------------------------------
      SUBROUTINE TOWLAW(PROPS, NPROPS, EPS, P, DP)
      INCLUDE 'ABA_PARAM.INC'
      DIMENSION PROPS(NPROPS)
      MODEL = NINT(PROPS(1))
      IF (MODEL .EQ. 1) THEN
C        power: p = A eps^n
         A = PROPS(4)
         XN = PROPS(5)
         P = A * EPS**XN
         DP = A * XN * EPS**(XN - 1.0D0)
      ELSE IF (MODEL .EQ. 2) THEN
C        exponential: A (exp(B eps) - 1), exp - 1 without cancellation
         A = PROPS(4)
         B = PROPS(5)
         X = MIN(B * EPS, 700.0D0)
         IF (ABS(X) .LT. 1.0D-3) THEN
            EM1 = X * (1.0D0 + X / 2.0D0 * (1.0D0 + X / 3.0D0 *
     1           (1.0D0 + X / 4.0D0 * (1.0D0 + X / 5.0D0 *
     2           (1.0D0 + X / 6.0D0)))))
         ELSE
            EM1 = EXP(X) - 1.0D0
         END IF
         P = A * EM1
         DP = A * B * EXP(X)
      ELSE IF (MODEL .EQ. 3) THEN
C        toll: p = kE Vf0^n ((1 - eps)^-n - 1)
         XKE = PROPS(4)
         XN = PROPS(5)
         VF0 = PROPS(6)
         C = XKE * VF0**XN
         P = C * ((1.0D0 - EPS)**(-XN) - 1.0D0)
         DP = C * XN * (1.0D0 - EPS)**(-XN - 1.0D0)
      ELSE
C        spline: cubic Hermite through (T, Y, D)
         K = NINT(PROPS(4))
         IT = 4
         IY = 4 + K
         ID = 4 + 2 * K
C        interval L: T(L) <= EPS < T(L+1); the last one beyond T(K)
         L = 1
         DO J = 1, K - 1
            IF (EPS .GE. PROPS(IT + J)) L = J
         END DO
         H = PROPS(IT + L + 1) - PROPS(IT + L)
         Y0 = PROPS(IY + L)
         Y1 = PROPS(IY + L + 1)
         D0 = PROPS(ID + L)
         D1 = PROPS(ID + L + 1)
         SLOPE = (Y1 - Y0) / H
         TT = (D0 + D1 - 2.0D0 * SLOPE) / H
         C0 = TT / H
         C1 = (SLOPE - D0) / H - TT
         S = EPS - PROPS(IT + L)
         P = ((C0 * S + C1) * S + D0) * S + Y0
         DP = (3.0D0 * C0 * S + 2.0D0 * C1) * S + D0
      END IF
      RETURN
      END
